<?xml version="1.0" encoding="UTF-8"?>
<!-- On-ramp merge (paper Section 5.1, Figure 3). Placeholders in braces are
     filled from GeometrySpec by trustmarl_cli/sim/network.py. -->
<nodes>
    <node id="main_in"   x="0"             y="0" type="priority"/>
    <node id="acc_start" x="{merge_x}"     y="0" type="priority"/>
    <node id="acc_end"   x="{acc_end_x}"   y="0" type="priority"/>
    <node id="exit_end"  x="{exit_end_x}"  y="0" type="priority"/>
    <node id="main_out"  x="{mainline_x}"  y="0" type="priority"/>
    <node id="ramp_in"   x="{ramp_in_x}"   y="{ramp_in_y}" type="priority"/>
</nodes>
