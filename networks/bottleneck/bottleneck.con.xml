<connections>
    <connection from="up" to="down" fromLane="0" toLane="0"/>
</connections>
