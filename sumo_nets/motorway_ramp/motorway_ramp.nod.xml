<nodes>
  <node id="A" x="0.00" y="0.00" type="dead_end"/>
  <node id="R" x="1250.00" y="-60.00" type="dead_end"/>
  <node id="B" x="1500.00" y="0.00" type="priority"/>
  <node id="C" x="2000.00" y="0.00" type="priority"/>
  <node id="D" x="3250.00" y="0.00" type="priority"/>
  <node id="E" x="4250.00" y="0.00" type="dead_end"/>
</nodes>
