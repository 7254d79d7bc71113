<connections>
    <connection from="on1" to="acc1" fromLane="0" toLane="0"/>
    <connection from="on2" to="acc2" fromLane="0" toLane="0"/>
    <connection from="mid" to="off" fromLane="0" toLane="0"/>
    <connection from="up" to="acc1" fromLane="0" toLane="1"/>
    <connection from="acc1" to="mid" fromLane="1" toLane="0"/>
    <connection from="mid" to="mid2" fromLane="0" toLane="0"/>
    <connection from="mid2" to="acc2" fromLane="0" toLane="1"/>
    <connection from="acc2" to="down" fromLane="1" toLane="0"/>
    <connection from="up" to="acc1" fromLane="1" toLane="2"/>
    <connection from="acc1" to="mid" fromLane="2" toLane="1"/>
    <connection from="mid" to="mid2" fromLane="1" toLane="1"/>
    <connection from="mid2" to="acc2" fromLane="1" toLane="2"/>
    <connection from="acc2" to="down" fromLane="2" toLane="1"/>
    <connection from="up" to="acc1" fromLane="2" toLane="3"/>
    <connection from="acc1" to="mid" fromLane="3" toLane="2"/>
    <connection from="mid" to="mid2" fromLane="2" toLane="2"/>
    <connection from="mid2" to="acc2" fromLane="2" toLane="3"/>
    <connection from="acc2" to="down" fromLane="3" toLane="2"/>
</connections>
