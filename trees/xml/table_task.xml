<?xml version="1.0" encoding="UTF-8"?>
<!-- The table task: one table, from the pickup area to its slot, with the person
     (anticipate tree show table_task; TableTaskBaseline is the baseline's); and the manipulation
     subtrees the chair task shares (Grasp, OpenGrippers, ReadyToDrive, ArmsHome).

     With anticipation (the paper): clear the task -> ready to drive (arms stowed) -> wait for the
     person -> Alg. 2 anticipates the pickup pose while the navigation follows it -> grasp (retried
     with re-perception) -> compliance on -> carry (Alg. 3) -> place and check the table where it
     rests -> update the layout -> arms home. The baseline: the touchscreen entry, then navigation,
     then the same with Alg. 3 without the goal term. A person who lets go mid-carry: the arms
     release the table safely and the task fails with co_carrier_released; the table was set down
     before its slot, and the next attempt (the mission's tree.task_attempts) fetches it again
     from where it stands (the person waited for there, Alg. 2 on that table alone). -->
<root BTCPP_format="4" main_tree_to_execute="TableTask">
  <include path="navigation.xml"/>

  <BehaviorTree ID="TableTask">
    <Sequence name="Table task">
      <ClearTask name="Start table task"/>
      <SubTree ID="ReadyToDrive"/>
      <WaitForPerson name="Wait for the person" area_key="{/mission/table_pickup_area}"/>
      <ParallelSuccessOnSelected name="Approach while anticipating" selected="Anticipate pickup pose"
                                 synchronise="false">
        <AnticipatePickupPose name="Anticipate pickup pose"/>
        <SubTree ID="Navigation" name="Drive to the pickup pose" goal="{/task/pickup_goal}"
                 target="pickup_goal" hold="true"/>
      </ParallelSuccessOnSelected>
      <SubTree ID="Grasp" name="Grasp table" cls="table"/>
      <EnableCompliance name="Compliance on"/>
      <SubTree ID="CarryOrRelease" anticipation="true"/>
      <SubTree ID="PlaceTable"/>
      <UpdateLayout name="Update layout"/>
      <SubTree ID="ArmsHome" name="Arms home"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="TableTaskBaseline">
    <Sequence name="Table task (baseline)">
      <ClearTask name="Start table task"/>
      <SubTree ID="ReadyToDrive"/>
      <Sequence name="Approach (touchscreen)">
        <TouchscreenInput name="Touchscreen input"/>
        <SubTree ID="Navigation" name="Drive to the pickup pose" goal="{/task/pickup_goal}"
                 target="pickup_goal"/>
      </Sequence>
      <SubTree ID="Grasp" name="Grasp table" cls="table"/>
      <EnableCompliance name="Compliance on"/>
      <SubTree ID="CarryOrRelease" anticipation="false"/>
      <SubTree ID="PlaceTable" tolerance="{@config.tree.baseline_slot_radius}" yaw_tolerance="3.1416 rad"/>
      <UpdateLayout name="Update layout"/>
      <SubTree ID="ArmsHome" name="Arms home"/>
    </Sequence>
  </BehaviorTree>

  <!-- Carry compliantly; when the carry fails (the person let go), let go of the table (even if
       a step fails) and fail with the carry's reason. -->
  <BehaviorTree ID="CarryOrRelease">
    <Fallback name="Carry or release">
      <CarryCompliant name="Carry compliantly" anticipation="{anticipation}"/>
      <Sequence name="Release safely">
        <ForceSuccess name="Let go (even if a step fails)">
          <Sequence name="Let go of the table">
            <StopBase name="Stop"/>
            <DisableCompliance name="Compliance off"/>
            <SubTree ID="OpenGrippers" name="Open grippers"/>
            <RetractFromGrasp name="Retract" lower="true"/>
            <MoveArmsHome name="Arms home"/>
          </Sequence>
        </ForceSuccess>
        <ReportCarryFailure name="Report the release" carry="Carry compliantly"/>
      </Sequence>
    </Fallback>
  </BehaviorTree>

  <!-- Placing is the grasp in reverse: stiff arms, open, move the hands down (the table's edge
       rests on them) and retract along the approach; then the table is checked where it rests
       (TableCheck); the arms go home after the layout update. -->
  <BehaviorTree ID="PlaceTable">
    <Sequence name="Place table">
      <StopBase name="Stop"/>
      <DisableCompliance name="Compliance off"/>
      <SubTree ID="OpenGrippers" name="Open grippers"/>
      <RetractFromGrasp name="Retract" lower="true"/>
      <SubTree ID="TableCheck" _autoremap="true"/>
    </Sequence>
  </BehaviorTree>

  <!-- The released table checked where it rests, as a chair is: the base backs off so the
       external views see it, then the sensor network's estimates taken since (the head camera's
       when those are missing or put it off its slot) must put it within tolerance / yaw_tolerance
       of its slot (PlaceTable's ports). Off it, or seen by
       nothing: the task fails (placement_off_slot, placement_unverified), nothing is recorded as
       placed, and the next attempt fetches the table again from where it stands. -->
  <BehaviorTree ID="TableCheck">
    <Sequence name="Check the table">
      <ForceSuccess name="Back off if it can">
        <BackAway name="Back off the table"/>
      </ForceSuccess>
      <VerifyPlacement name="Table on its slot?" tolerance="{tolerance}" yaw_tolerance="{yaw_tolerance}"/>
    </Sequence>
  </BehaviorTree>

  <!-- A grasp of a table or chair, tried grasp.grasp_retries more times, with re-perception, when
       it slips: open -> arms to pre-grasp (joint space) -> look at the object -> align the base
       and perceive again -> two-step Cartesian reach -> close -> grasp detected? -->
  <BehaviorTree ID="Grasp">
    <PyRetry num_retries="{@config.grasp.grasp_retries}">
      <Sequence name="{name}: attempt">
        <SetGrippers name="Open grippers" closed="false"/>
        <MoveArmsToPregrasp name="Arms to pre-grasp" cls="{cls}"/>
        <LookAtObject name="Look at the object"/>
        <AlignAndPerceive name="Align and perceive"/>
        <ReachGrasp name="Reach grasp poses"/>
        <SetGrippers name="Close grippers" closed="true"/>
        <GraspDetected name="Grasp detected?"/>
      </Sequence>
    </PyRetry>
  </BehaviorTree>

  <!-- Opening to let go, tried three times: the object is free at the first command, but the
       fingers may still jitter on its faces when the first open times out; failing there would
       end the task with the object let go and the arms not yet retracted. -->
  <BehaviorTree ID="OpenGrippers">
    <PyRetry num_failures="3">
      <SetGrippers name="{name}: open" closed="false"/>
    </PyRetry>
  </BehaviorTree>

  <!-- Arms stowed and nothing held before a task drives off: a task that failed half way (a
       release that timed out) leaves the arms out over furniture, which the next task would
       otherwise sweep along. -->
  <BehaviorTree ID="ReadyToDrive">
    <Fallback name="Ready to drive">
      <ArmsStowed name="Arms stowed?"/>
      <Sequence name="Stow the arms">
        <StopBase name="Stop"/>
        <DisableCompliance name="Compliance off"/>
        <SubTree ID="OpenGrippers" name="Let go of anything held"/>
        <ForceSuccess name="Retract if it can">
          <RetractFromGrasp name="Retract"/>
        </ForceSuccess>
        <SubTree ID="ArmsHome" name="Arms home"/>
      </Sequence>
    </Fallback>
  </BehaviorTree>

  <!-- Arms home, tried twice: after a placement the layout is updated first, so an arm that does
       not converge once (a finger caught on the edge it let go) does not undo a placed object. -->
  <BehaviorTree ID="ArmsHome">
    <PyRetry name="Arms home" num_failures="2">
      <MoveArmsHome name="{name}: move"/>
    </PyRetry>
  </BehaviorTree>

  <TreeNodesModel>
    <SubTree ID="Grasp">
      <input_port name="cls">The object class: table or chair</input_port>
    </SubTree>
    <SubTree ID="CarryOrRelease">
      <input_port name="anticipation">Alg. 3 with the goal term (true) or the baseline (false)</input_port>
    </SubTree>
    <SubTree ID="PlaceTable">
      <input_port name="tolerance" default="0.08">The released table seen farther from its slot is off it, m: the placement target (5 cm) plus the scene model's error of a table at rest; the baseline's is where its carry ends (tree.baseline_slot_radius)</input_port>
      <input_port name="yaw_tolerance" default="0.07">... or with a larger yaw error, rad (4 deg; the baseline has none: pi)</input_port>
    </SubTree>
  </TreeNodesModel>
</root>
