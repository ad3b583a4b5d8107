<?xml version="1.0" encoding="UTF-8"?>
<!-- Road types of the sample arterial: 50 km/h everywhere. -->
<types>
    <type id="arterial" numLanes="2" speed="13.89" priority="3"/>
    <type id="major_side" numLanes="2" speed="13.89" priority="2"/>
    <type id="side" numLanes="1" speed="13.89" priority="1"/>
</types>
