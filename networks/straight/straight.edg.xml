<edges>
    <edge id="road" from="A" to="B" numLanes="1" speed="30.0" length="40000"/>
</edges>
