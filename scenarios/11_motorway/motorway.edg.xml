<edges>
    <edge id="up" from="in" to="m1" numLanes="3" speed="33.33" priority="3"/>
    <edge id="acc1" from="m1" to="m1e" numLanes="4" speed="33.33" priority="3"/>
    <edge id="mid" from="m1e" to="dv" numLanes="3" speed="33.33" priority="3"/>
    <edge id="mid2" from="dv" to="m2" numLanes="3" speed="33.33" priority="3"/>
    <edge id="acc2" from="m2" to="m2e" numLanes="4" speed="33.33" priority="3"/>
    <edge id="down" from="m2e" to="out" numLanes="3" speed="33.33" priority="3"/>
    <edge id="on1" from="r1" to="m1" numLanes="1" speed="22.22" priority="1"/>
    <edge id="off" from="dv" to="x" numLanes="1" speed="22.22" priority="1"/>
    <edge id="on2" from="r2" to="m2" numLanes="1" speed="22.22" priority="1"/>
</edges>
