<?xml version="1.0" encoding="UTF-8"?>
<!-- Mainline: up -> merge (lane 0 is the acceleration lane) -> exit -> down.
     The ramp joins lane 0 of "merge". -->
<edges>
    <edge id="up"    from="main_in"   to="acc_start" numLanes="2" speed="{mainline_speed}" width="{lane_width}" priority="3"/>
    <edge id="merge" from="acc_start" to="acc_end"   numLanes="3" speed="{mainline_speed}" width="{lane_width}" priority="3"/>
    <edge id="exit"  from="acc_end"   to="exit_end"  numLanes="2" speed="{mainline_speed}" width="{lane_width}" priority="3"/>
    <edge id="down"  from="exit_end"  to="main_out"  numLanes="2" speed="{mainline_speed}" width="{lane_width}" priority="3"/>
    <edge id="ramp"  from="ramp_in"   to="acc_start" numLanes="1" speed="{ramp_speed}"     width="{lane_width}" priority="1"/>
</edges>
