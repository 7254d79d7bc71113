<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T06:08:44.459284+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="straight2.nod.xml"/>
        <edge-files value="straight2.edg.xml"/>
    </input>

    <output>
        <output-file value="straight2.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,3000.00,0.00" origBoundary="0.00,0.00,3000.00,0.00" projParameter="!"/>

    <edge id="road" from="A" to="B" priority="-1" length="3000.00">
        <lane id="road_0" index="0" speed="30.00" length="3000.00" shape="0.00,-4.80 3000.00,-4.80"/>
        <lane id="road_1" index="1" speed="30.00" length="3000.00" shape="0.00,-1.60 3000.00,-1.60"/>
    </edge>

    <junction id="A" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-6.40"/>
    <junction id="B" type="dead_end" x="3000.00" y="0.00" incLanes="road_0 road_1" intLanes="" shape="3000.00,-6.40 3000.00,0.00"/>

</net>
