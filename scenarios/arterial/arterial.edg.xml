<?xml version="1.0" encoding="UTF-8"?>
<!-- Edges of the sample arterial; types in arterial.typ.xml. An approach A_B ends in A_B_bay,
     60 m with one more lane on the left: the left-turn lane (netconvert guesses the connections). -->
<edges>
    <edge id="W_J1" from="W" to="J1_Wb" type="arterial" numLanes="2"/>
    <edge id="W_J1_bay" from="J1_Wb" to="J1" type="arterial" numLanes="3"/>
    <edge id="J1_W" from="J1" to="W" type="arterial" numLanes="2"/>
    <edge id="J1_J2" from="J1" to="J2_J1b" type="arterial" numLanes="2"/>
    <edge id="J1_J2_bay" from="J2_J1b" to="J2" type="arterial" numLanes="3"/>
    <edge id="J2_J1" from="J2" to="J1_J2b" type="arterial" numLanes="2"/>
    <edge id="J2_J1_bay" from="J1_J2b" to="J1" type="arterial" numLanes="3"/>
    <edge id="J2_J3" from="J2" to="J3_J2b" type="arterial" numLanes="2"/>
    <edge id="J2_J3_bay" from="J3_J2b" to="J3" type="arterial" numLanes="3"/>
    <edge id="J3_J2" from="J3" to="J2_J3b" type="arterial" numLanes="2"/>
    <edge id="J3_J2_bay" from="J2_J3b" to="J2" type="arterial" numLanes="3"/>
    <edge id="J3_J4" from="J3" to="J4_J3b" type="arterial" numLanes="2"/>
    <edge id="J3_J4_bay" from="J4_J3b" to="J4" type="arterial" numLanes="3"/>
    <edge id="J4_J3" from="J4" to="J3_J4b" type="arterial" numLanes="2"/>
    <edge id="J4_J3_bay" from="J3_J4b" to="J3" type="arterial" numLanes="3"/>
    <edge id="J4_J5" from="J4" to="J5_J4b" type="arterial" numLanes="2"/>
    <edge id="J4_J5_bay" from="J5_J4b" to="J5" type="arterial" numLanes="3"/>
    <edge id="J5_J4" from="J5" to="J4_J5b" type="arterial" numLanes="2"/>
    <edge id="J5_J4_bay" from="J4_J5b" to="J4" type="arterial" numLanes="3"/>
    <edge id="J5_E" from="J5" to="E" type="arterial" numLanes="2"/>
    <edge id="E_J5" from="E" to="J5_Eb" type="arterial" numLanes="2"/>
    <edge id="E_J5_bay" from="J5_Eb" to="J5" type="arterial" numLanes="3"/>
    <edge id="N1_J1" from="N1" to="J1_N1b" type="side" numLanes="1"/>
    <edge id="N1_J1_bay" from="J1_N1b" to="J1" type="side" numLanes="2"/>
    <edge id="J1_N1" from="J1" to="N1" type="side" numLanes="1"/>
    <edge id="S1_J1" from="S1" to="J1_S1b" type="side" numLanes="1"/>
    <edge id="S1_J1_bay" from="J1_S1b" to="J1" type="side" numLanes="2"/>
    <edge id="J1_S1" from="J1" to="S1" type="side" numLanes="1"/>
    <edge id="N2_J2" from="N2" to="J2_N2b" type="side" numLanes="1"/>
    <edge id="N2_J2_bay" from="J2_N2b" to="J2" type="side" numLanes="2"/>
    <edge id="J2_N2" from="J2" to="N2" type="side" numLanes="1"/>
    <edge id="S2_J2" from="S2" to="J2_S2b" type="side" numLanes="1"/>
    <edge id="S2_J2_bay" from="J2_S2b" to="J2" type="side" numLanes="2"/>
    <edge id="J2_S2" from="J2" to="S2" type="side" numLanes="1"/>
    <edge id="N3_J3" from="N3" to="J3_N3b" type="major_side" numLanes="2"/>
    <edge id="N3_J3_bay" from="J3_N3b" to="J3" type="major_side" numLanes="3"/>
    <edge id="J3_N3" from="J3" to="N3" type="major_side" numLanes="2"/>
    <edge id="S3_J3" from="S3" to="J3_S3b" type="major_side" numLanes="2"/>
    <edge id="S3_J3_bay" from="J3_S3b" to="J3" type="major_side" numLanes="3"/>
    <edge id="J3_S3" from="J3" to="S3" type="major_side" numLanes="2"/>
    <edge id="N4_J4" from="N4" to="J4_N4b" type="side" numLanes="1"/>
    <edge id="N4_J4_bay" from="J4_N4b" to="J4" type="side" numLanes="2"/>
    <edge id="J4_N4" from="J4" to="N4" type="side" numLanes="1"/>
    <edge id="S4_J4" from="S4" to="J4_S4b" type="side" numLanes="1"/>
    <edge id="S4_J4_bay" from="J4_S4b" to="J4" type="side" numLanes="2"/>
    <edge id="J4_S4" from="J4" to="S4" type="side" numLanes="1"/>
    <edge id="N5_J5" from="N5" to="J5_N5b" type="side" numLanes="1"/>
    <edge id="N5_J5_bay" from="J5_N5b" to="J5" type="side" numLanes="2"/>
    <edge id="J5_N5" from="J5" to="N5" type="side" numLanes="1"/>
    <edge id="S5_J5" from="S5" to="J5_S5b" type="side" numLanes="1"/>
    <edge id="S5_J5_bay" from="J5_S5b" to="J5" type="side" numLanes="2"/>
    <edge id="J5_S5" from="J5" to="S5" type="side" numLanes="1"/>
</edges>
