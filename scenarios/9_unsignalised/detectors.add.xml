<additional>
    <inductionLoop id="S0P0_0" lane="S0P0_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="S1P1_0" lane="S1P1_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="S2P2_0" lane="S2P2_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="Q01P0_0" lane="Q01P0_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="Q11P1_0" lane="Q11P1_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="Q21P2_0" lane="Q21P2_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="P0P1_0" lane="P0P1_0" pos="-50" period="60" file="NUL"/>
    <inductionLoop id="P2P1_0" lane="P2P1_0" pos="-50" period="60" file="NUL"/>
    <inductionLoop id="Q02Q12_0" lane="Q02Q12_0" pos="-20" period="60" file="NUL"/>
    <inductionLoop id="Q22Q12_0" lane="Q22Q12_0" pos="-20" period="60" file="NUL"/>
</additional>
