<routes>
    <!-- One policy, three driver styles, set the SUMO way: tau -> T, minGap -> g_min, decel -> b_comf,
         maxSpeed -> v_des, accel -> a_max (sumo_rlcf.sumo.control.vtype_style). -->
    <vType id="leader" length="5" minGap="2" maxSpeed="40" color="0.85,0.2,0.2">
        <param key="rlcf.speed_profile" value="ou:seed=3"/>
    </vType>
    <vType id="sporty" length="5" tau="0.8" minGap="1.5" decel="3" maxSpeed="25" accel="3" color="0.9,0.6,0.1">
        <param key="rlcf.policy" value="styled"/>
    </vType>
    <vType id="normal" length="5" tau="1.5" minGap="2" decel="2" maxSpeed="15" accel="2" color="0.2,0.4,0.9">
        <param key="rlcf.policy" value="styled"/>
    </vType>
    <vType id="timid" length="5" tau="2.2" minGap="3" decel="1.5" maxSpeed="20" accel="1.2" color="0.3,0.7,0.3">
        <param key="rlcf.policy" value="styled"/>
    </vType>
    <route id="road" edges="road"/>
    <!-- each follower starts at its own equilibrium gap g_min + T v behind a 5 m car at 7.5 m/s -->
    <vehicle id="leader" type="leader" route="road" depart="0" departPos="400.000" departSpeed="7.5000"/>
    <vehicle id="sporty_1" type="sporty" route="road" depart="0" departPos="387.500" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="normal_2" type="normal" route="road" depart="0" departPos="369.250" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="timid_3" type="timid" route="road" depart="0" departPos="344.750" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="sporty_4" type="sporty" route="road" depart="0" departPos="332.250" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="normal_5" type="normal" route="road" depart="0" departPos="314.000" departSpeed="7.5000" insertionChecks="none"/>
    <vehicle id="timid_6" type="timid" route="road" depart="0" departPos="289.500" departSpeed="7.5000" insertionChecks="none"/>
</routes>
