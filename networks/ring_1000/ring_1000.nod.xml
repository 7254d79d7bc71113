<nodes>
    <node id="ring0" x="3819.719" y="0.000" type="priority"/>
    <node id="ring1" x="0.000" y="3819.719" type="priority"/>
    <node id="ring2" x="-3819.719" y="0.000" type="priority"/>
    <node id="ring3" x="-0.000" y="-3819.719" type="priority"/>
</nodes>
