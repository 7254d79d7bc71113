<routes>
    <vType id="leader" length="5" minGap="2" maxSpeed="40" color="0.85,0.2,0.2">
        <param key="rlcf.speed_profile" value="ou"/>
    </vType>
    <vType id="rl" length="5" minGap="2" maxSpeed="30" carFollowModel="IDM" accel="2" decel="2" tau="1.5" delta="4" speedDev="0" color="0.2,0.4,0.9">
        <param key="rlcf.policy" value="default"/>
    </vType>
    <route id="road" edges="road"/>
    <vehicle id="leader" type="leader" route="road" depart="0" departPos="400.000" departSpeed="7.5000"/>
    <vehicle id="rl_1" type="rl" route="road" depart="0" departPos="381.750" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="rl_2" type="rl" route="road" depart="0" departPos="363.500" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="rl_3" type="rl" route="road" depart="0" departPos="345.250" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="rl_4" type="rl" route="road" depart="0" departPos="327.000" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="rl_5" type="rl" route="road" depart="0" departPos="308.750" departSpeed="7.5000" insertionChecks="none"/>
</routes>
