<connections>
  <connection from="main1" fromLane="0" to="main2" toLane="1"/>
  <connection from="main1" fromLane="1" to="main2" toLane="2"/>
  <connection from="main1" fromLane="2" to="main2" toLane="3"/>
  <connection from="ramp" fromLane="0" to="main2" toLane="0"/>
  <connection from="main2" fromLane="1" to="main3" toLane="0"/>
  <connection from="main2" fromLane="2" to="main3" toLane="1"/>
  <connection from="main2" fromLane="3" to="main3" toLane="2"/>
  <connection from="main3" fromLane="1" to="main4" toLane="0"/>
  <connection from="main3" fromLane="2" to="main4" toLane="1"/>
</connections>
