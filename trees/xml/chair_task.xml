<?xml version="1.0" encoding="UTF-8"?>
<!-- The chair task: the robot alone grasps the backrest and pushes the chair to its slot
     (anticipate tree show chair_task). Clear the task -> ready to drive (arms stowed) -> select
     the chair and its slot -> drive behind the backrest -> grasp (retried with re-perception) ->
     push to the slot -> release -> check the chair where it rests, grasp it again when it is off
     (ChairCheck) -> update the layout -> arms home. No compliance. -->
<root BTCPP_format="4" main_tree_to_execute="ChairTask">
  <include path="table_task.xml"/>

  <BehaviorTree ID="ChairTask">
    <Sequence name="Chair task">
      <ClearTask name="Start chair task"/>
      <SubTree ID="ReadyToDrive"/>
      <SelectChair name="Select chair and slot"/>
      <SubTree ID="Navigation" name="Drive behind the chair" goal="{/task/pickup_goal}" target="pickup_goal"/>
      <SubTree ID="Grasp" name="Grasp backrest" cls="chair"/>
      <SubTree ID="PushOrRelease" name="Push or release"/>
      <SubTree ID="ReleaseChair" name="Release chair"/>
      <SubTree ID="ChairCheck"/>
      <UpdateLayout name="Update layout"/>
      <SubTree ID="ArmsHome" name="Arms home"/>
    </Sequence>
  </BehaviorTree>

  <!-- The push; when it fails, let go of the backrest and report the push's failure. -->
  <BehaviorTree ID="PushOrRelease">
    <Fallback>
      <PushChairToSlot name="Push chair to slot"/>
      <Sequence name="Release the chair">
        <Sequence name="Let go of the chair">
          <StopBase name="Stop"/>
          <DisableCompliance name="Compliance off"/>
          <SubTree ID="OpenGrippers" name="Open grippers"/>
          <RetractFromGrasp name="Retract"/>
          <BackAway name="Back away"/>
          <MoveArmsHome name="Arms home"/>
        </Sequence>
        <Fail name="Report the push failure"/>
      </Sequence>
    </Fallback>
  </BehaviorTree>

  <!-- Letting go of the backrest: open, retract up, back the base off (the hands are over the
       backrest, the way home would sweep through it); the arms go home later. -->
  <BehaviorTree ID="ReleaseChair">
    <Sequence>
      <StopBase name="Stop"/>
      <DisableCompliance name="Compliance off"/>
      <SubTree ID="OpenGrippers" name="Open grippers"/>
      <RetractFromGrasp name="Retract"/>
      <BackAway name="Back away"/>
    </Sequence>
  </BehaviorTree>

  <!-- The released chair checked where it rests, and grasped again (up to chair.max_regrasps
       times) when it is off its slot. Never fails: after the last re-grasp the chair is left
       where it stands (the layout update records its error). -->
  <BehaviorTree ID="ChairCheck">
    <Fallback name="Chair on its slot">
      <VerifyChairOnSlot name="Chair on its slot?"/>
      <PyRetry name="Correct the chair" num_failures="{@config.chair.max_regrasps}">
        <Sequence name="Grasp again and correct">
          <SubTree ID="ArmsHome" name="Arms home before the re-grasp"/>
          <SubTree ID="Navigation" name="Drive behind the chair again" goal="{/task/pickup_goal}"
                   target="pickup_goal"/>
          <SubTree ID="Grasp" name="Grasp backrest again" cls="chair"/>
          <SubTree ID="PushOrRelease" name="Push again or release"/>
          <SubTree ID="ReleaseChair" name="Release chair again"/>
          <VerifyChairOnSlot name="Chair on its slot now?"/>
        </Sequence>
      </PyRetry>
      <AlwaysSuccess name="Leave it as it stands"/>
    </Fallback>
  </BehaviorTree>
</root>
