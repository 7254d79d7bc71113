<additional>
    <inductionLoop id="up_0" lane="up_0" pos="500" period="60" file="NUL"/>
    <inductionLoop id="up_1" lane="up_1" pos="500" period="60" file="NUL"/>
    <inductionLoop id="up_2" lane="up_2" pos="500" period="60" file="NUL"/>
    <inductionLoop id="mid_0" lane="mid_0" pos="400" period="60" file="NUL"/>
    <inductionLoop id="mid_1" lane="mid_1" pos="400" period="60" file="NUL"/>
    <inductionLoop id="mid_2" lane="mid_2" pos="400" period="60" file="NUL"/>
    <inductionLoop id="down_0" lane="down_0" pos="400" period="60" file="NUL"/>
    <inductionLoop id="down_1" lane="down_1" pos="400" period="60" file="NUL"/>
    <inductionLoop id="down_2" lane="down_2" pos="400" period="60" file="NUL"/>
    <inductionLoop id="acc1_0" lane="acc1_0" pos="200" period="60" file="NUL"/>
    <inductionLoop id="acc2_0" lane="acc2_0" pos="200" period="60" file="NUL"/>
    <inductionLoop id="on1_0" lane="on1_0" pos="-50" period="60" file="NUL"/>
    <inductionLoop id="off_0" lane="off_0" pos="100" period="60" file="NUL"/>
    <inductionLoop id="on2_0" lane="on2_0" pos="-50" period="60" file="NUL"/>
</additional>
