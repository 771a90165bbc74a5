<?xml version="1.0" encoding="UTF-8"?>
<!-- Navigation to a goal on the blackboard, with recovery (anticipate tree show navigation).

     Navigation (a SubTree): NavigateTo re-reads its goal every tick (replanning is the
     navigator's); when it fails, stop, let the cost map's marks expire, and try again, up to
     nav.max_recoveries times; then fail with the navigator's failure name (no_progress,
     goal_in_collision...) in /mission/failure. Preempting it cancels the navigation. Navigate
     (the file's main tree) shows the robot's speed-and-separation guard above it. -->
<root BTCPP_format="4" main_tree_to_execute="Navigate">

  <BehaviorTree ID="Navigate">
    <SeparationMonitor name="Separation guard">
      <SubTree ID="Navigation" name="Navigate" goal="{/task/nav_goal}" target="nav_goal"/>
    </SeparationMonitor>
  </BehaviorTree>

  <BehaviorTree ID="Navigation">
    <PyRetry num_retries="{@config.nav.max_recoveries}">
      <Fallback name="{name}: attempt">
        <NavigateTo name="Drive to {target}" goal_key="{goal}" hold="{hold}"/>
        <Sequence name="Recover">
          <StopBase name="Stop the base"/>
          <Wait name="Let the cost map clear" duration="{@config.tree.nav_recovery_wait}"/>
          <Fail name="Retry navigation"/>
        </Sequence>
      </Fallback>
    </PyRetry>
  </BehaviorTree>

  <TreeNodesModel>
    <SubTree ID="Navigation">
      <input_port name="goal">Blackboard key of the (x, y, theta) goal in map</input_port>
      <input_port name="target">The goal's name in the drive's node name (the key's last part)</input_port>
      <input_port name="hold" default="false">Never succeed: stay at the goal and follow it when it moves</input_port>
    </SubTree>
  </TreeNodesModel>
</root>
