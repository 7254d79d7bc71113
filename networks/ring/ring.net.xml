<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T06:08:44.553397+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="ring.nod.xml"/>
        <edge-files value="ring.edg.xml"/>
    </input>

    <output>
        <output-file value="ring.net.xml"/>
    </output>

    <processing>
        <offset.disable-normalization value="true"/>
    </processing>

    <junctions>
        <no-internal-links value="true"/>
        <no-turnarounds value="true"/>
    </junctions>

</netconvertConfiguration>
-->

<net version="1.20" junctionCornerDetail="5" limitTurnSpeed="5.50" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/net_file.xsd">

    <location netOffset="0.00,0.00" convBoundary="-36.61,-36.61,36.61,36.61" origBoundary="-36.61,-36.61,36.61,36.61" projParameter="!"/>

    <edge id="ring0" from="ring0" to="ring1" priority="-1" length="57.50" shape="36.61,0.00 35.90,7.14 33.82,14.01 30.44,20.34 25.88,25.88 20.34,30.44 14.01,33.82 7.14,35.90 0.00,36.61">
        <lane id="ring0_0" index="0" speed="30.00" length="57.50" shape="38.20,0.16 37.48,7.45 35.31,14.62 31.78,21.23 27.02,27.02 21.23,31.78 14.62,35.31 7.45,37.48 0.16,38.20"/>
    </edge>
    <edge id="ring1" from="ring1" to="ring2" priority="-1" length="57.50" shape="0.00,36.61 -7.14,35.90 -14.01,33.82 -20.34,30.44 -25.88,25.88 -30.44,20.34 -33.82,14.01 -35.90,7.14 -36.61,0.00">
        <lane id="ring1_0" index="0" speed="30.00" length="57.50" shape="-0.16,38.20 -7.45,37.48 -14.62,35.31 -21.23,31.78 -27.02,27.02 -31.78,21.23 -35.31,14.62 -37.48,7.45 -38.20,0.16"/>
    </edge>
    <edge id="ring2" from="ring2" to="ring3" priority="-1" length="57.50" shape="-36.61,0.00 -35.90,-7.14 -33.82,-14.01 -30.44,-20.34 -25.88,-25.88 -20.34,-30.44 -14.01,-33.82 -7.14,-35.90 0.00,-36.61">
        <lane id="ring2_0" index="0" speed="30.00" length="57.50" shape="-38.20,-0.16 -37.48,-7.45 -35.31,-14.62 -31.78,-21.23 -27.02,-27.02 -21.23,-31.78 -14.62,-35.31 -7.45,-37.48 -0.16,-38.20"/>
    </edge>
    <edge id="ring3" from="ring3" to="ring0" priority="-1" length="57.50" shape="0.00,-36.61 7.14,-35.90 14.01,-33.82 20.34,-30.44 25.88,-25.88 30.44,-20.34 33.82,-14.01 35.90,-7.14 36.61,0.00">
        <lane id="ring3_0" index="0" speed="30.00" length="57.50" shape="0.16,-38.20 7.45,-37.48 14.62,-35.31 21.23,-31.78 27.02,-27.02 31.78,-21.23 35.31,-14.62 37.48,-7.45 38.20,-0.16"/>
    </edge>

    <junction id="ring0" type="priority" x="36.61" y="0.00" incLanes="ring3_0" intLanes="" shape="39.79,-0.32 36.61,-0.00 39.79,0.32 39.82,0.08 39.82,0.00 39.82,-0.08 39.81,-0.18">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring1" type="priority" x="0.00" y="36.61" incLanes="ring0_0" intLanes="" shape="0.32,39.79 0.00,36.61 -0.32,39.79 -0.08,39.82 -0.00,39.82 0.08,39.82 0.18,39.81">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring2" type="priority" x="-36.61" y="0.00" incLanes="ring1_0" intLanes="" shape="-39.79,0.32 -36.61,0.00 -39.79,-0.32 -39.82,-0.08 -39.82,-0.00 -39.82,0.08 -39.81,0.18">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring3" type="priority" x="0.00" y="-36.61" incLanes="ring2_0" intLanes="" shape="0.00,-36.61 0.32,-39.79 0.08,-39.82 0.00,-39.82 -0.08,-39.82 -0.18,-39.81 -0.32,-39.79">
        <request index="0" response="0" foes="0"/>
    </junction>

    <connection from="ring0" to="ring1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring1" to="ring2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring2" to="ring3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring3" to="ring0" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
