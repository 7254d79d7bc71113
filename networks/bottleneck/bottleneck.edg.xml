<edges>
    <edge id="up" from="in" to="drop" numLanes="2" speed="30.0" length="2000"/>
    <edge id="down" from="drop" to="out" numLanes="1" speed="30.0" length="1500"/>
</edges>
