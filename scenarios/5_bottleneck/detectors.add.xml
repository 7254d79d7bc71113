<additional>
    <inductionLoop id="up_0" lane="up_0" pos="1000" period="60" file="NUL"/>
    <inductionLoop id="up_1" lane="up_1" pos="1000" period="60" file="NUL"/>
    <inductionLoop id="down" lane="down_0" pos="500" period="60" file="NUL"/>
</additional>
