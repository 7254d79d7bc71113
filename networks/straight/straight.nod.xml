<nodes>
    <node id="A" x="0" y="0"/>
    <node id="B" x="40000" y="0"/>
</nodes>
