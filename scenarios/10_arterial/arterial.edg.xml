<edges>
    <edge id="WA" from="W" to="A" numLanes="2" speed="13.89" priority="3"/>
    <edge id="AW" from="A" to="W" numLanes="2" speed="13.89" priority="3"/>
    <edge id="AB" from="A" to="B" numLanes="2" speed="8.33" priority="3"/>
    <edge id="BA" from="B" to="A" numLanes="2" speed="8.33" priority="3"/>
    <edge id="BJ" from="B" to="J" numLanes="2" speed="13.89" priority="3"/>
    <edge id="JB" from="J" to="B" numLanes="2" speed="13.89" priority="3"/>
    <edge id="JE" from="J" to="E" numLanes="2" speed="13.89" priority="3"/>
    <edge id="EJ" from="E" to="J" numLanes="2" speed="13.89" priority="3"/>
    <edge id="NJ" from="N" to="J" numLanes="1" speed="13.89" priority="1"/>
    <edge id="JN" from="J" to="N" numLanes="1" speed="13.89" priority="1"/>
    <edge id="SJ" from="S" to="J" numLanes="1" speed="13.89" priority="1"/>
    <edge id="JS" from="J" to="S" numLanes="1" speed="13.89" priority="1"/>
</edges>
