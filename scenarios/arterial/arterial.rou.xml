<?xml version="1.0" encoding="UTF-8"?>
<!-- Demand of the sample arterial: 10 minutes (0-600 s), 411 vehicles. Main street through traffic
     about 600 veh/h per direction, turning flows to and from the cross streets, cross-street through
     traffic (heaviest at J3). Flows with `number` have determinable vehicle ids (flowid.N); the
     sumocfg jitters their departures (random-depart-offset), so arrivals are not periodic. -->
<routes>
    <vType id="car" vClass="passenger" length="4.8" minGap="2.5" accel="2.6" decel="4.5" sigma="0.5"
           speedFactor="normc(1,0.1,0.2,2)" emissionClass="HBEFA3/PC_G_EU4"/>
    <vType id="truck" vClass="truck" length="12.0" minGap="3.0" accel="1.3" decel="4.0" sigma="0.5"
           speedFactor="normc(0.95,0.05,0.2,2)" emissionClass="HBEFA3/HDV"/>
    <route id="r_W_E" edges="W_J1 W_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_E"/>
    <route id="r_E_W" edges="E_J5 E_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_W"/>
    <route id="r_W_N2" edges="W_J1 W_J1_bay J1_J2 J1_J2_bay J2_N2"/>
    <route id="r_W_S3" edges="W_J1 W_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_S3"/>
    <route id="r_W_N4" edges="W_J1 W_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_N4"/>
    <route id="r_W_S5" edges="W_J1 W_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_S5"/>
    <route id="r_E_S4" edges="E_J5 E_J5_bay J5_J4 J5_J4_bay J4_S4"/>
    <route id="r_E_N3" edges="E_J5 E_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_N3"/>
    <route id="r_E_S2" edges="E_J5 E_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_S2"/>
    <route id="r_E_N1" edges="E_J5 E_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_N1"/>
    <route id="r_N1_E" edges="N1_J1 N1_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_E"/>
    <route id="r_S1_E" edges="S1_J1 S1_J1_bay J1_J2 J1_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_E"/>
    <route id="r_S2_E" edges="S2_J2 S2_J2_bay J2_J3 J2_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_E"/>
    <route id="r_N3_E" edges="N3_J3 N3_J3_bay J3_J4 J3_J4_bay J4_J5 J4_J5_bay J5_E"/>
    <route id="r_S3_W" edges="S3_J3 S3_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_W"/>
    <route id="r_N4_W" edges="N4_J4 N4_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_W"/>
    <route id="r_N5_W" edges="N5_J5 N5_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_W"/>
    <route id="r_S5_W" edges="S5_J5 S5_J5_bay J5_J4 J5_J4_bay J4_J3 J4_J3_bay J3_J2 J3_J2_bay J2_J1 J2_J1_bay J1_W"/>
    <route id="r_N1_S1" edges="N1_J1 N1_J1_bay J1_S1"/>
    <route id="r_S2_N2" edges="S2_J2 S2_J2_bay J2_N2"/>
    <route id="r_N3_S3" edges="N3_J3 N3_J3_bay J3_S3"/>
    <route id="r_S3_N3" edges="S3_J3 S3_J3_bay J3_N3"/>
    <route id="r_N4_S4" edges="N4_J4 N4_J4_bay J4_S4"/>
    <route id="r_S5_N5" edges="S5_J5 S5_J5_bay J5_N5"/>
    <flow id="car_W_E" type="car" route="r_W_E" begin="0" end="600" number="100" departLane="best" departSpeed="max"/>
    <flow id="truck_W_E" type="truck" route="r_W_E" begin="0" end="600" number="5" departLane="best" departSpeed="max"/>
    <flow id="car_E_W" type="car" route="r_E_W" begin="0" end="600" number="95" departLane="best" departSpeed="max"/>
    <flow id="truck_E_W" type="truck" route="r_E_W" begin="0" end="600" number="5" departLane="best" departSpeed="max"/>
    <flow id="car_W_N2" type="car" route="r_W_N2" begin="0" end="600" number="10" departLane="best" departSpeed="max"/>
    <flow id="car_W_S3" type="car" route="r_W_S3" begin="0" end="600" number="12" departLane="best" departSpeed="max"/>
    <flow id="car_W_N4" type="car" route="r_W_N4" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_W_S5" type="car" route="r_W_S5" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_E_S4" type="car" route="r_E_S4" begin="0" end="600" number="10" departLane="best" departSpeed="max"/>
    <flow id="car_E_N3" type="car" route="r_E_N3" begin="0" end="600" number="12" departLane="best" departSpeed="max"/>
    <flow id="car_E_S2" type="car" route="r_E_S2" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_E_N1" type="car" route="r_E_N1" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_N1_E" type="car" route="r_N1_E" begin="0" end="600" number="10" departLane="best" departSpeed="max"/>
    <flow id="car_S1_E" type="car" route="r_S1_E" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_S2_E" type="car" route="r_S2_E" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_N3_E" type="car" route="r_N3_E" begin="0" end="600" number="12" departLane="best" departSpeed="max"/>
    <flow id="car_S3_W" type="car" route="r_S3_W" begin="0" end="600" number="12" departLane="best" departSpeed="max"/>
    <flow id="car_N4_W" type="car" route="r_N4_W" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_N5_W" type="car" route="r_N5_W" begin="0" end="600" number="8" departLane="best" departSpeed="max"/>
    <flow id="car_S5_W" type="car" route="r_S5_W" begin="0" end="600" number="10" departLane="best" departSpeed="max"/>
    <flow id="car_N1_S1" type="car" route="r_N1_S1" begin="0" end="600" number="6" departLane="best" departSpeed="max"/>
    <flow id="car_S2_N2" type="car" route="r_S2_N2" begin="0" end="600" number="6" departLane="best" departSpeed="max"/>
    <flow id="car_N3_S3" type="car" route="r_N3_S3" begin="0" end="600" number="15" departLane="best" departSpeed="max"/>
    <flow id="car_S3_N3" type="car" route="r_S3_N3" begin="0" end="600" number="15" departLane="best" departSpeed="max"/>
    <flow id="car_N4_S4" type="car" route="r_N4_S4" begin="0" end="600" number="6" departLane="best" departSpeed="max"/>
    <flow id="car_S5_N5" type="car" route="r_S5_N5" begin="0" end="600" number="6" departLane="best" departSpeed="max"/>
</routes>
