<?xml version="1.0" encoding="UTF-8"?>
<!-- Sample arterial (cosim): a 1.8 km main street W-E with five signalised junctions J1..J5
     (x = 0, 350, 650, 1000, 1300 m) and their cross streets N_k/S_k, 200 m each way.
     J*_*b nodes start the 60 m left-turn bays of each approach. -->
<nodes>
    <node id="W" x="-250.00" y="0.00" type="priority"/>
    <node id="E" x="1550.00" y="0.00" type="priority"/>
    <node id="J1" x="0.00" y="0.00" type="traffic_light"/>
    <node id="J2" x="350.00" y="0.00" type="traffic_light"/>
    <node id="J3" x="650.00" y="0.00" type="traffic_light"/>
    <node id="J4" x="1000.00" y="0.00" type="traffic_light"/>
    <node id="J5" x="1300.00" y="0.00" type="traffic_light"/>
    <node id="N1" x="0.00" y="200.00" type="priority"/>
    <node id="S1" x="0.00" y="-200.00" type="priority"/>
    <node id="N2" x="350.00" y="200.00" type="priority"/>
    <node id="S2" x="350.00" y="-200.00" type="priority"/>
    <node id="N3" x="650.00" y="200.00" type="priority"/>
    <node id="S3" x="650.00" y="-200.00" type="priority"/>
    <node id="N4" x="1000.00" y="200.00" type="priority"/>
    <node id="S4" x="1000.00" y="-200.00" type="priority"/>
    <node id="N5" x="1300.00" y="200.00" type="priority"/>
    <node id="S5" x="1300.00" y="-200.00" type="priority"/>
    <node id="J1_Wb" x="-60.00" y="0.00" type="priority"/>
    <node id="J2_J1b" x="290.00" y="0.00" type="priority"/>
    <node id="J1_J2b" x="60.00" y="0.00" type="priority"/>
    <node id="J3_J2b" x="590.00" y="0.00" type="priority"/>
    <node id="J2_J3b" x="410.00" y="0.00" type="priority"/>
    <node id="J4_J3b" x="940.00" y="0.00" type="priority"/>
    <node id="J3_J4b" x="710.00" y="0.00" type="priority"/>
    <node id="J5_J4b" x="1240.00" y="0.00" type="priority"/>
    <node id="J4_J5b" x="1060.00" y="0.00" type="priority"/>
    <node id="J5_Eb" x="1360.00" y="0.00" type="priority"/>
    <node id="J1_N1b" x="0.00" y="60.00" type="priority"/>
    <node id="J1_S1b" x="0.00" y="-60.00" type="priority"/>
    <node id="J2_N2b" x="350.00" y="60.00" type="priority"/>
    <node id="J2_S2b" x="350.00" y="-60.00" type="priority"/>
    <node id="J3_N3b" x="650.00" y="60.00" type="priority"/>
    <node id="J3_S3b" x="650.00" y="-60.00" type="priority"/>
    <node id="J4_N4b" x="1000.00" y="60.00" type="priority"/>
    <node id="J4_S4b" x="1000.00" y="-60.00" type="priority"/>
    <node id="J5_N5b" x="1300.00" y="60.00" type="priority"/>
    <node id="J5_S5b" x="1300.00" y="-60.00" type="priority"/>
</nodes>
