<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by hand (not exported): drive to the goal on /task/nav_goal through a SubTree that
     recovers from a failed navigation, then look at the goal and wait. -->
<root BTCPP_format="4" main_tree_to_execute="DriveAndLook">
  <BehaviorTree ID="DriveAndLook">
    <Sequence name="Drive and look">
      <SubTree ID="DriveTo" name="Drive to the goal" goal="{/task/nav_goal}" pause="0.5"/>
      <Action ID="LookAt" name="Look at the goal" key="{/task/nav_goal}" height="0.4 m"/>
      <Wait name="Pause at the goal" duration="0.5"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="DriveTo">
    <RetryUntilSuccessful name="Drive with recovery" num_attempts="3">
      <Fallback name="Attempt">
        <NavigateTo name="Drive" goal_key="{goal}"/>
        <ForceFailure name="Recover, then try again">
          <SubTree ID="Recover" _autoremap="true"/>
        </ForceFailure>
      </Fallback>
    </RetryUntilSuccessful>
  </BehaviorTree>

  <BehaviorTree ID="Recover">
    <Sequence name="Recover">
      <StopBase name="Stop the base"/>
      <Wait name="Let the cost map clear" duration="{pause}"/>
    </Sequence>
  </BehaviorTree>

  <TreeNodesModel>
    <SubTree ID="DriveTo">
      <input_port name="goal">The (x, y, theta) goal in map</input_port>
      <input_port name="pause" default="1.0">Wait after a failed drive, s</input_port>
    </SubTree>
  </TreeNodesModel>
</root>
