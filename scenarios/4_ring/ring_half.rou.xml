<routes>
    <vType id="rl" length="5" minGap="2" maxSpeed="30" carFollowModel="IDM" accel="2" decel="2" tau="1.5" delta="4" speedDev="0" color="0.2,0.4,0.9">
        <param key="rlcf.policy" value="default"/>
    </vType>
    <vType id="human" length="5" minGap="2" maxSpeed="15" carFollowModel="IDM" accel="0.5" decel="1.5" tau="1.5" delta="4" speedDev="0" color="0.6,0.6,0.6"/>
    <route id="from0" edges="ring0 ring1 ring2 ring3" repeat="1000"/>
    <route id="from1" edges="ring1 ring2 ring3 ring0" repeat="1000"/>
    <route id="from2" edges="ring2 ring3 ring0 ring1" repeat="1000"/>
    <route id="from3" edges="ring3 ring0 ring1 ring2" repeat="1000"/>
    <vehicle id="v21" type="human" route="from3" depart="0" departPos="52.045" departSpeed="0"/>
    <vehicle id="v20" type="rl" route="from3" depart="0" departPos="41.591" departSpeed="0"/>
    <vehicle id="v19" type="human" route="from3" depart="0" departPos="31.136" departSpeed="0"/>
    <vehicle id="v18" type="rl" route="from3" depart="0" departPos="20.682" departSpeed="0"/>
    <vehicle id="v17" type="human" route="from3" depart="0" departPos="10.227" departSpeed="0"/>
    <vehicle id="v16" type="rl" route="from2" depart="0" departPos="57.273" departSpeed="0"/>
    <vehicle id="v15" type="human" route="from2" depart="0" departPos="46.818" departSpeed="0"/>
    <vehicle id="v14" type="rl" route="from2" depart="0" departPos="36.364" departSpeed="0"/>
    <vehicle id="v13" type="human" route="from2" depart="0" departPos="25.909" departSpeed="0"/>
    <vehicle id="v12" type="rl" route="from2" depart="0" departPos="15.455" departSpeed="0"/>
    <vehicle id="v11" type="human" route="from2" depart="0" departPos="5.000" departSpeed="0"/>
    <vehicle id="v10" type="rl" route="from1" depart="0" departPos="52.045" departSpeed="0"/>
    <vehicle id="v09" type="human" route="from1" depart="0" departPos="41.591" departSpeed="0"/>
    <vehicle id="v08" type="rl" route="from1" depart="0" departPos="31.136" departSpeed="0"/>
    <vehicle id="v07" type="human" route="from1" depart="0" departPos="20.682" departSpeed="0"/>
    <vehicle id="v06" type="rl" route="from1" depart="0" departPos="10.227" departSpeed="0"/>
    <vehicle id="v05" type="human" route="from0" depart="0" departPos="57.273" departSpeed="0"/>
    <vehicle id="v04" type="rl" route="from0" depart="0" departPos="46.818" departSpeed="0"/>
    <vehicle id="v03" type="human" route="from0" depart="0" departPos="36.364" departSpeed="0"/>
    <vehicle id="v02" type="rl" route="from0" depart="0" departPos="25.909" departSpeed="0"/>
    <vehicle id="v01" type="human" route="from0" depart="0" departPos="15.455" departSpeed="0"/>
    <vehicle id="v00" type="rl" route="from0" depart="0" departPos="7.000" departSpeed="0"/>
</routes>
