<nodes>
    <node id="W" x="-300" y="0" type="priority"/>
    <node id="E" x="800" y="0" type="priority"/>
    <node id="W2" x="-250" y="400" type="priority"/>
    <node id="E2" x="750" y="400" type="priority"/>
    <node id="P0" x="0" y="0" type="priority"/>
    <node id="S0" x="0" y="-250" type="priority"/>
    <node id="N0" x="0" y="600" type="priority"/>
    <node id="Q01" x="0" y="200" type="right_before_left"/>
    <node id="Q02" x="0" y="400" type="right_before_left"/>
    <node id="P1" x="250" y="0" type="priority"/>
    <node id="S1" x="250" y="-250" type="priority"/>
    <node id="N1" x="250" y="600" type="priority"/>
    <node id="Q11" x="250" y="200" type="right_before_left"/>
    <node id="Q12" x="250" y="400" type="allway_stop"/>
    <node id="P2" x="500" y="0" type="priority"/>
    <node id="S2" x="500" y="-250" type="priority"/>
    <node id="N2" x="500" y="600" type="priority"/>
    <node id="Q21" x="500" y="200" type="right_before_left"/>
    <node id="Q22" x="500" y="400" type="right_before_left"/>
</nodes>
