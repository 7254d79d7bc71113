<?xml version="1.0" encoding="UTF-8"?>

<!-- generated on 2026-12-14T06:08:44.647117+00:00 by Eclipse SUMO netconvert 1.28.0
<netconvertConfiguration xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/netconvertConfiguration.xsd">

    <input>
        <node-files value="ring_1000.nod.xml"/>
        <edge-files value="ring_1000.edg.xml"/>
    </input>

    <output>
        <output-file value="ring_1000.net.xml"/>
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

    <location netOffset="0.00,0.00" convBoundary="-3819.72,-3819.72,3819.72,3819.72" origBoundary="-3819.72,-3819.72,3819.72,3819.72" projParameter="!"/>

    <edge id="ring0" from="ring0" to="ring1" priority="-1" length="6000.00" shape="3819.72,0.00 3746.32,745.19 3528.96,1461.74 3175.98,2122.12 2700.95,2700.95 2122.12,3175.98 1461.74,3528.96 745.19,3746.32 0.00,3819.72">
        <lane id="ring0_0" index="0" speed="30.00" length="6000.00" shape="3821.31,0.16 3747.90,745.50 3530.45,1462.36 3177.32,2123.01 2702.09,2702.09 2123.01,3177.32 1462.36,3530.45 745.50,3747.90 0.16,3821.31"/>
    </edge>
    <edge id="ring1" from="ring1" to="ring2" priority="-1" length="6000.00" shape="0.00,3819.72 -745.19,3746.32 -1461.74,3528.96 -2122.12,3175.98 -2700.95,2700.95 -3175.98,2122.12 -3528.96,1461.74 -3746.32,745.19 -3819.72,0.00">
        <lane id="ring1_0" index="0" speed="30.00" length="6000.00" shape="-0.16,3821.31 -745.50,3747.90 -1462.36,3530.45 -2123.01,3177.32 -2702.09,2702.09 -3177.32,2123.01 -3530.45,1462.36 -3747.90,745.50 -3821.31,0.16"/>
    </edge>
    <edge id="ring2" from="ring2" to="ring3" priority="-1" length="6000.00" shape="-3819.72,0.00 -3746.32,-745.19 -3528.96,-1461.74 -3175.98,-2122.12 -2700.95,-2700.95 -2122.12,-3175.98 -1461.74,-3528.96 -745.19,-3746.32 0.00,-3819.72">
        <lane id="ring2_0" index="0" speed="30.00" length="6000.00" shape="-3821.31,-0.16 -3747.90,-745.50 -3530.45,-1462.36 -3177.32,-2123.01 -2702.09,-2702.09 -2123.01,-3177.32 -1462.36,-3530.45 -745.50,-3747.90 -0.16,-3821.31"/>
    </edge>
    <edge id="ring3" from="ring3" to="ring0" priority="-1" length="6000.00" shape="0.00,-3819.72 745.19,-3746.32 1461.74,-3528.96 2122.12,-3175.98 2700.95,-2700.95 3175.98,-2122.12 3528.96,-1461.74 3746.32,-745.19 3819.72,0.00">
        <lane id="ring3_0" index="0" speed="30.00" length="6000.00" shape="0.16,-3821.31 745.50,-3747.90 1462.36,-3530.45 2123.01,-3177.32 2702.09,-2702.09 3177.32,-2123.01 3530.45,-1462.36 3747.90,-745.50 3821.31,-0.16"/>
    </edge>

    <junction id="ring0" type="priority" x="3819.72" y="0.00" incLanes="ring3_0" intLanes="" shape="3822.90,-0.31 3819.72,0.00 3822.90,0.31 3822.93,0.08 3822.93,0.00 3822.93,-0.08 3822.92,-0.18">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring1" type="priority" x="0.00" y="3819.72" incLanes="ring0_0" intLanes="" shape="0.31,3822.90 0.00,3819.72 -0.31,3822.90 -0.08,3822.93 -0.00,3822.93 0.08,3822.93 0.18,3822.92">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring2" type="priority" x="-3819.72" y="0.00" incLanes="ring1_0" intLanes="" shape="-3822.90,0.31 -3819.72,0.00 -3822.90,-0.31 -3822.93,-0.08 -3822.93,-0.00 -3822.93,0.08 -3822.92,0.18">
        <request index="0" response="0" foes="0"/>
    </junction>
    <junction id="ring3" type="priority" x="0.00" y="-3819.72" incLanes="ring2_0" intLanes="" shape="0.00,-3819.72 0.31,-3822.90 0.08,-3822.93 0.00,-3822.93 -0.08,-3822.93 -0.18,-3822.92 -0.31,-3822.90">
        <request index="0" response="0" foes="0"/>
    </junction>

    <connection from="ring0" to="ring1" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring1" to="ring2" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring2" to="ring3" fromLane="0" toLane="0" dir="s" state="M"/>
    <connection from="ring3" to="ring0" fromLane="0" toLane="0" dir="s" state="M"/>

</net>
