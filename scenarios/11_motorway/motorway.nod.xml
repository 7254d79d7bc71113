<nodes>
    <node id="in" x="0" y="0" type="priority"/>
    <node id="m1" x="800" y="0" type="priority"/>
    <node id="m1e" x="1050" y="0" type="priority"/>
    <node id="dv" x="1750" y="0" type="priority"/>
    <node id="m2" x="2350" y="0" type="priority"/>
    <node id="m2e" x="2600" y="0" type="priority"/>
    <node id="out" x="3300" y="0" type="priority"/>
    <node id="r1" x="500" y="-200" type="priority"/>
    <node id="x" x="2000" y="-200" type="priority"/>
    <node id="r2" x="2100" y="-200" type="priority"/>
</nodes>
