<nodes>
    <node id="ring0" x="36.606" y="0.000" type="priority"/>
    <node id="ring1" x="0.000" y="36.606" type="priority"/>
    <node id="ring2" x="-36.606" y="0.000" type="priority"/>
    <node id="ring3" x="-0.000" y="-36.606" type="priority"/>
</nodes>
