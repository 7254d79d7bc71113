<edges>
    <edge id="road" from="A" to="B" numLanes="2" speed="30.0" length="3000"/>
</edges>
