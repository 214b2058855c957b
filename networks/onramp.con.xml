<?xml version="1.0" encoding="UTF-8"?>
<!-- The acceleration lane (merge_0) is a dead end: ramp vehicles must change
     to merge_1 before its end (sumo-facts: netconvert then marks it as an
     acceleration lane). -->
<connections>
    <connection from="up"    to="merge" fromLane="0" toLane="1"/>
    <connection from="up"    to="merge" fromLane="1" toLane="2"/>
    <connection from="ramp"  to="merge" fromLane="0" toLane="0"/>
    <connection from="merge" to="exit"  fromLane="1" toLane="0"/>
    <connection from="merge" to="exit"  fromLane="2" toLane="1"/>
    <connection from="exit"  to="down"  fromLane="0" toLane="0"/>
    <connection from="exit"  to="down"  fromLane="1" toLane="1"/>
    <delete     from="merge" to="exit"  fromLane="0" toLane="0"/>
</connections>
