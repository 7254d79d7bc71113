<additional>
    <inductionLoop id="A1B1_0" lane="A1B1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="A1B1_1" lane="A1B1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C1B1_0" lane="C1B1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C1B1_1" lane="C1B1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B0B1_0" lane="B0B1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B0B1_1" lane="B0B1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B2B1_0" lane="B2B1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B2B1_1" lane="B2B1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B1C1_0" lane="B1C1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="B1C1_1" lane="B1C1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="D1C1_0" lane="D1C1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="D1C1_1" lane="D1C1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C0C1_0" lane="C0C1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C0C1_1" lane="C0C1_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C2C1_0" lane="C2C1_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="C2C1_1" lane="C2C1_1" pos="-30" period="60" file="NUL"/>
</additional>
