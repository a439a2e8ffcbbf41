<nodes>
  <node id="n0" x="318.326047" y="0.000000" type="priority"/>
  <node id="n1" x="0.000000" y="318.326047" type="priority"/>
  <node id="n2" x="-318.326047" y="0.000000" type="priority"/>
  <node id="n3" x="-0.000000" y="-318.326047" type="priority"/>
</nodes>
