<routes>
    <vType id="rl" length="5" minGap="2" maxSpeed="15" carFollowModel="IDM" accel="2" decel="2" tau="1.5" delta="4" speedDev="0" color="0.2,0.4,0.9">
        <param key="rlcf.policy" value="default"/>
    </vType>
    <vType id="human" length="5" minGap="2" maxSpeed="15" carFollowModel="IDM" accel="2" decel="2" tau="1.5" delta="4" speedDev="0" color="0.6,0.6,0.6"/>
    <vTypeDistribution id="mix" vTypes="rl human" probabilities="0.5 0.5"/>
    <route id="through" edges="up down"/>
    <flow id="demand0" type="mix" route="through" begin="0" end="300" vehsPerHour="1000" departLane="random" departSpeed="desired"/>
    <flow id="demand1" type="mix" route="through" begin="300" end="600" vehsPerHour="1500" departLane="random" departSpeed="desired"/>
    <flow id="demand2" type="mix" route="through" begin="600" end="900" vehsPerHour="2000" departLane="random" departSpeed="desired"/>
    <flow id="demand3" type="mix" route="through" begin="900" end="1800" vehsPerHour="2800" departLane="random" departSpeed="desired"/>
</routes>
