<edges>
  <edge id="main1" from="A" to="B" numLanes="3" speed="33.33" priority="3" width="3.5"/>
  <edge id="ramp" from="R" to="B" numLanes="1" speed="22.22" priority="1" width="3.5" shape="1250.00,-60.00 1400.00,-10.50 1500.00,-10.50"/>
  <edge id="main2" from="B" to="C" numLanes="4" speed="33.33" priority="3" width="3.5"/>
  <edge id="main3" from="C" to="D" numLanes="3" speed="33.33" priority="3" width="3.5"/>
  <edge id="main4" from="D" to="E" numLanes="2" speed="33.33" priority="3" width="3.5"/>
</edges>
