<additional>
    <inductionLoop id="WA_0" lane="WA_0" pos="450" period="60" file="NUL"/>
    <inductionLoop id="WA_1" lane="WA_1" pos="450" period="60" file="NUL"/>
    <inductionLoop id="AB_0" lane="AB_0" pos="300" period="60" file="NUL"/>
    <inductionLoop id="AB_1" lane="AB_1" pos="300" period="60" file="NUL"/>
    <inductionLoop id="BJ_0" lane="BJ_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="BJ_1" lane="BJ_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="JE_0" lane="JE_0" pos="100" period="60" file="NUL"/>
    <inductionLoop id="JE_1" lane="JE_1" pos="100" period="60" file="NUL"/>
    <inductionLoop id="EJ_0" lane="EJ_0" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="EJ_1" lane="EJ_1" pos="-30" period="60" file="NUL"/>
    <inductionLoop id="BA_0" lane="BA_0" pos="300" period="60" file="NUL"/>
    <inductionLoop id="BA_1" lane="BA_1" pos="300" period="60" file="NUL"/>
</additional>
