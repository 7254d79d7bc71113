<nodes>
    <node id="W" x="0" y="0" type="priority"/>
    <node id="A" x="600" y="0" type="priority"/>
    <node id="B" x="1000" y="0" type="priority"/>
    <node id="E" x="2200" y="0" type="priority"/>
    <node id="J" x="1500" y="0" type="traffic_light" tlType="static"/>
    <node id="N" x="1500" y="300" type="priority"/>
    <node id="S" x="1500" y="-300" type="priority"/>
</nodes>
