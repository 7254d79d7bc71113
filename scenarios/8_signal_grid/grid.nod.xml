<nodes>
    <node id="A0" x="0" y="0" type="traffic_light" tlType="static"/>
    <node id="A1" x="0" y="200" type="traffic_light" tlType="actuated"/>
    <node id="A2" x="0" y="400" type="traffic_light" tlType="static"/>
    <node id="A3" x="0" y="600" type="traffic_light" tlType="actuated"/>
    <node id="B0" x="200" y="0" type="traffic_light" tlType="actuated"/>
    <node id="B1" x="200" y="200" type="traffic_light" tlType="static"/>
    <node id="B2" x="200" y="400" type="traffic_light" tlType="actuated"/>
    <node id="B3" x="200" y="600" type="traffic_light" tlType="static"/>
    <node id="C0" x="400" y="0" type="traffic_light" tlType="static"/>
    <node id="C1" x="400" y="200" type="traffic_light" tlType="actuated"/>
    <node id="C2" x="400" y="400" type="traffic_light" tlType="static"/>
    <node id="C3" x="400" y="600" type="traffic_light" tlType="actuated"/>
    <node id="D0" x="600" y="0" type="traffic_light" tlType="actuated"/>
    <node id="D1" x="600" y="200" type="traffic_light" tlType="static"/>
    <node id="D2" x="600" y="400" type="traffic_light" tlType="actuated"/>
    <node id="D3" x="600" y="600" type="traffic_light" tlType="static"/>
    <node id="W0" x="-200" y="0" type="priority"/>
    <node id="E0" x="800" y="0" type="priority"/>
    <node id="W1" x="-200" y="200" type="priority"/>
    <node id="E1" x="800" y="200" type="priority"/>
    <node id="W2" x="-200" y="400" type="priority"/>
    <node id="E2" x="800" y="400" type="priority"/>
    <node id="W3" x="-200" y="600" type="priority"/>
    <node id="E3" x="800" y="600" type="priority"/>
    <node id="SA" x="0" y="-200" type="priority"/>
    <node id="NA" x="0" y="800" type="priority"/>
    <node id="SB" x="200" y="-200" type="priority"/>
    <node id="NB" x="200" y="800" type="priority"/>
    <node id="SC" x="400" y="-200" type="priority"/>
    <node id="NC" x="400" y="800" type="priority"/>
    <node id="SD" x="600" y="-200" type="priority"/>
    <node id="ND" x="600" y="800" type="priority"/>
</nodes>
