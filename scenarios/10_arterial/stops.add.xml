<additional>
    <busStop id="stop_WA" lane="WA_0" startPos="300" endPos="330" lines="1"/>
    <busStop id="stop_AB" lane="AB_0" startPos="180" endPos="210" lines="1"/>
    <busStop id="stop_JE" lane="JE_0" startPos="250" endPos="280" lines="1"/>
    <busStop id="stop_EJ" lane="EJ_0" startPos="250" endPos="280" lines="1"/>
    <busStop id="stop_BA" lane="BA_0" startPos="180" endPos="210" lines="1"/>
    <busStop id="stop_AW" lane="AW_0" startPos="250" endPos="280" lines="1"/>
</additional>
