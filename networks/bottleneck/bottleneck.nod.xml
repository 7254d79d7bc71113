<nodes>
    <node id="in" x="0" y="0"/>
    <node id="drop" x="2000" y="0" type="priority"/>
    <node id="out" x="3500" y="0"/>
</nodes>
