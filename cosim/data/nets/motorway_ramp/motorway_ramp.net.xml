<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-18T06:46:09.295198+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="/work/main/sumo_nets/motorway_ramp/motorway_ramp.nod.xml"/>
        <edge-files value="/work/main/sumo_nets/motorway_ramp/motorway_ramp.edg.xml"/>
        <connection-files value="/work/main/sumo_nets/motorway_ramp/motorway_ramp.con.xml"/>
    </input>

    <output>
        <output-file value="/work/main/sumo_nets/motorway_ramp/motorway_ramp.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="0.00,-60.00,4250.00,0.00" origBoundary="0.00,-60.00,4250.00,0.00" projParameter="!"/>

    <edge id=":B_0" function="internal">
        <lane id=":B_0_0" index="0" speed="33.33" length="3.00" width="3.50" shape="1498.50,-8.75 1501.50,-8.75"/>
        <lane id=":B_0_1" index="1" speed="33.33" length="3.00" width="3.50" shape="1498.50,-5.25 1501.50,-5.25"/>
        <lane id=":B_0_2" index="2" speed="33.33" length="3.00" width="3.50" shape="1498.50,-1.75 1501.50,-1.75"/>
    </edge>
    <edge id=":B_3" function="internal">
        <lane id=":B_3_0" index="0" speed="27.77" length="3.00" width="3.50" shape="1498.50,-12.25 1501.50,-12.25"/>
    </edge>
    <edge id=":C_0" function="internal">
        <lane id=":C_0_0" index="0" speed="33.33" length="8.00" width="3.50" shape="1996.00,-8.75 2004.00,-8.75"/>
        <lane id=":C_0_1" index="1" speed="33.33" length="8.00" width="3.50" shape="1996.00,-5.25 2004.00,-5.25"/>
        <lane id=":C_0_2" index="2" speed="33.33" length="8.00" width="3.50" shape="1996.00,-1.75 2004.00,-1.75"/>
    </edge>
    <edge id=":D_0" function="internal">
        <lane id=":D_0_0" index="0" speed="33.33" length="8.00" width="3.50" shape="3246.00,-5.25 3254.00,-5.25"/>
        <lane id=":D_0_1" index="1" speed="33.33" length="8.00" width="3.50" shape="3246.00,-1.75 3254.00,-1.75"/>
    </edge>

    <edge id="main1" from="A" to="B" priority="3">
        <lane id="main1_0" index="0" speed="33.33" length="1498.50" width="3.50" shape="0.00,-8.75 1498.50,-8.75"/>
        <lane id="main1_1" index="1" speed="33.33" length="1498.50" width="3.50" shape="0.00,-5.25 1498.50,-5.25"/>
        <lane id="main1_2" index="2" speed="33.33" length="1498.50" width="3.50" shape="0.00,-1.75 1498.50,-1.75"/>
    </edge>
    <edge id="main2" from="B" to="C" priority="3">
        <lane id="main2_0" index="0" speed="33.33" length="494.50" width="3.50" acceleration="1" shape="1501.50,-12.25 1996.00,-12.25"/>
        <lane id="main2_1" index="1" speed="33.33" length="494.50" width="3.50" shape="1501.50,-8.75 1996.00,-8.75"/>
        <lane id="main2_2" index="2" speed="33.33" length="494.50" width="3.50" shape="1501.50,-5.25 1996.00,-5.25"/>
        <lane id="main2_3" index="3" speed="33.33" length="494.50" width="3.50" shape="1501.50,-1.75 1996.00,-1.75"/>
    </edge>
    <edge id="main3" from="C" to="D" priority="3">
        <lane id="main3_0" index="0" speed="33.33" length="1242.00" width="3.50" shape="2004.00,-8.75 3246.00,-8.75"/>
        <lane id="main3_1" index="1" speed="33.33" length="1242.00" width="3.50" shape="2004.00,-5.25 3246.00,-5.25"/>
        <lane id="main3_2" index="2" speed="33.33" length="1242.00" width="3.50" shape="2004.00,-1.75 3246.00,-1.75"/>
    </edge>
    <edge id="main4" from="D" to="E" priority="3">
        <lane id="main4_0" index="0" speed="33.33" length="996.00" width="3.50" shape="3254.00,-5.25 4250.00,-5.25"/>
        <lane id="main4_1" index="1" speed="33.33" length="996.00" width="3.50" shape="3254.00,-1.75 4250.00,-1.75"/>
    </edge>
    <edge id="ramp" from="R" to="B" priority="1" shape="1250.00,-60.00 1400.00,-10.50 1500.00,-10.50">
        <lane id="ramp_0" index="0" speed="22.22" length="255.89" width="3.50" shape="1250.55,-61.66 1400.28,-12.25 1498.50,-12.25"/>
    </edge>

    <junction id="A" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-10.50"/>
    <junction id="B" type="priority" x="1500.00" y="0.00" incLanes="main1_0 main1_1 main1_2 ramp_0" intLanes=":B_0_0 :B_0_1 :B_0_2 :B_3_0" shape="1501.50,0.00 1501.50,-14.00 1498.50,-14.00 1498.50,0.00">
        <request index="0" response="0000" foes="0000" cont="0"/>
        <request index="1" response="0000" foes="0000" cont="0"/>
        <request index="2" response="0000" foes="0000" cont="0"/>
        <request index="3" response="0000" foes="0000" cont="0"/>
    </junction>
    <junction id="C" type="priority" x="2000.00" y="0.00" incLanes="main2_0 main2_1 main2_2 main2_3" intLanes=":C_0_0 :C_0_1 :C_0_2" shape="2004.00,0.00 2004.00,-10.50 2000.96,-11.41 1999.04,-13.09 1997.81,-13.74 1996.00,-14.00 1996.00,0.00">
        <request index="0" response="000" foes="000" cont="0"/>
        <request index="1" response="000" foes="000" cont="0"/>
        <request index="2" response="000" foes="000" cont="0"/>
    </junction>
    <junction id="D" type="priority" x="3250.00" y="0.00" incLanes="main3_0 main3_1 main3_2" intLanes=":D_0_0 :D_0_1" shape="3254.00,0.00 3254.00,-7.00 3250.96,-7.91 3249.04,-9.59 3247.81,-10.24 3246.00,-10.50 3246.00,0.00">
        <request index="0" response="00" foes="00" cont="0"/>
        <request index="1" response="00" foes="00" cont="0"/>
    </junction>
    <junction id="E" type="dead_end" x="4250.00" y="0.00" incLanes="main4_0 main4_1" intLanes="" shape="4250.00,-7.00 4250.00,0.00"/>
    <junction id="R" type="dead_end" x="1250.00" y="-60.00" incLanes="" intLanes="" shape="1250.00,-60.00 1251.10,-63.32"/>

    <connection from="main1" to="main2" fromLane="0" toLane="1" via=":B_0_0" dir="s" state="M"/>
    <connection from="main1" to="main2" fromLane="1" toLane="2" via=":B_0_1" dir="s" state="M"/>
    <connection from="main1" to="main2" fromLane="2" toLane="3" via=":B_0_2" dir="s" state="M"/>
    <connection from="main2" to="main3" fromLane="1" toLane="0" via=":C_0_0" dir="s" state="M"/>
    <connection from="main2" to="main3" fromLane="2" toLane="1" via=":C_0_1" dir="s" state="M"/>
    <connection from="main2" to="main3" fromLane="3" toLane="2" via=":C_0_2" dir="s" state="M"/>
    <connection from="main3" to="main4" fromLane="1" toLane="0" via=":D_0_0" dir="s" state="M"/>
    <connection from="main3" to="main4" fromLane="2" toLane="1" via=":D_0_1" dir="s" state="M"/>
    <connection from="ramp" to="main2" fromLane="0" toLane="0" via=":B_3_0" dir="s" state="M"/>

    <connection from=":B_0" to="main2" fromLane="0" toLane="1" dir="s" state="M"/>
    <connection from=":B_0" to="main2" fromLane="1" toLane="2" dir="s" state="M"/>
    <connection from=":B_0" to="main2" fromLane="2" toLane="3" dir="s" state="M"/>
    <connection from=":B_3" to="main2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_0" to="main3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":C_0" to="main3" fromLane="1" toLane="1" dir="s" state="M"/>
    <connection from=":C_0" to="main3" fromLane="2" toLane="2" dir="s" state="M"/>
    <connection from=":D_0" to="main4" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from=":D_0" to="main4" fromLane="1" toLane="1" dir="s" state="M"/>

</net>
