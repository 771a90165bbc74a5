<?xml version="1.0" encoding="UTF-8"?>
<!-- The occluded-corner navigation experiment (paper Sec. IV-A, Table I; anticipate bench nav):
     drive to /task/nav_goal with Algorithm 1 beside the navigation (CornerRun) or without it
     (CornerRunBaseline: the robot's local cost map holds only its own laser, the very same
     navigator without the virtual cloud of predicted persons). The separation guard shows the
     robot's speed-and-separation guard (clear, limiting, stopped) in the snapshots. -->
<root BTCPP_format="4" main_tree_to_execute="CornerRun">
  <include path="navigation.xml"/>

  <BehaviorTree ID="CornerRun">
    <ParallelSuccessOnSelected name="Corner run" selected="Separation guard" synchronise="false">
      <ProjectPredictedPersons name="Project predicted persons"/>
      <SeparationMonitor name="Separation guard">
        <SubTree ID="Navigation" name="Navigate to goal" goal="{/task/nav_goal}" target="nav_goal"/>
      </SeparationMonitor>
    </ParallelSuccessOnSelected>
  </BehaviorTree>

  <BehaviorTree ID="CornerRunBaseline">
    <ParallelSuccessOnSelected name="Corner run (baseline)" selected="Separation guard" synchronise="false">
      <SeparationMonitor name="Separation guard">
        <SubTree ID="Navigation" name="Navigate to goal" goal="{/task/nav_goal}" target="nav_goal"/>
      </SeparationMonitor>
    </ParallelSuccessOnSelected>
  </BehaviorTree>
</root>
