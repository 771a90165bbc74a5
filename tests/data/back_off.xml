<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by hand (not exported): back the base straight off 3 m at the chair release's speed,
     a drive of several seconds on direct velocity commands (cmd_vel), not on Nav2
     (tests/test_ros2_watchdog.py). -->
<root BTCPP_format="4" main_tree_to_execute="BackOff">
  <BehaviorTree ID="BackOff">
    <Action ID="BackAway" name="Back off" distance="3.0 m" speed="{@config.chair.max_lin}"
            timeout="60 s"/>
  </BehaviorTree>
</root>
