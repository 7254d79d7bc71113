<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T06:08:44.742419+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="bottleneck.nod.xml"/>
        <edge-files value="bottleneck.edg.xml"/>
        <connection-files value="bottleneck.con.xml"/>
    </input>

    <output>
        <output-file value="bottleneck.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="0.00,0.00,3500.00,0.00" origBoundary="0.00,0.00,3500.00,0.00" projParameter="!"/>

    <edge id="down" from="drop" to="out" priority="-1" length="1500.00">
        <lane id="down_0" index="0" speed="30.00" length="1500.00" shape="2004.00,-1.60 3500.00,-1.60"/>
    </edge>
    <edge id="up" from="in" to="drop" priority="-1" length="2000.00">
        <lane id="up_0" index="0" speed="30.00" length="2000.00" shape="0.00,-4.80 1996.00,-4.80"/>
        <lane id="up_1" index="1" speed="30.00" length="2000.00" shape="0.00,-1.60 1996.00,-1.60"/>
    </edge>

    <junction id="drop" type="priority" x="2000.00" y="0.00" incLanes="up_0 up_1" intLanes="" shape="2004.00,0.00 2004.00,-3.20 2000.97,-4.03 1999.03,-5.57 1997.79,-6.16 1996.00,-6.40 1996.00,0.00">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="in" type="dead_end" x="0.00" y="0.00" incLanes="" intLanes="" shape="0.00,0.00 0.00,-6.40"/>
    <junction id="out" type="dead_end" x="3500.00" y="0.00" incLanes="down_0" intLanes="" shape="3500.00,-3.20 3500.00,0.00"/>

    <connection from="up" to="down" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
