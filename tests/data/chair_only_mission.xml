<?xml version="1.0" encoding="UTF-8"?>
<!-- Written by hand (not exported): a mission that places chairs only, one after the other, with
     a simpler chair task than the built-in one (no stowing first, no check of the chair where it
     rests). The retry counts and the recovery wait come from the run's config. One BehaviorTree,
     no SubTree: reading it and writing it back gives the same elements (tests/test_tree_xml.py);
     tests/test_demo.py runs it on tests/data/chair_small.yaml. -->
<root BTCPP_format="4" main_tree_to_execute="ChairsOnly">
  <BehaviorTree ID="ChairsOnly">
    <SafetyGuard name="Safety guard">
      <ReactiveFallback name="Chairs only">
        <LayoutEmpty name="All chairs placed?"/>
        <KeepRunningUntilFailure name="Chair after chair">
          <Sequence name="One chair">
            <SlotAndObjectAvailable name="Chair slot and chair?" cls="chair" area_key="{/mission/chair_pickup_area}"/>
            <ClearTask name="Start the chair"/>
            <SelectChair name="Select chair and slot"/>
            <PyRetry name="Drive behind the chair" num_retries="{@config.nav.max_recoveries}">
              <Fallback name="Drive or recover">
                <NavigateTo name="Drive" goal_key="{/task/pickup_goal}"/>
                <ForceFailure name="Recover">
                  <Wait name="Let the cost map clear" duration="{@config.tree.nav_recovery_wait}"/>
                </ForceFailure>
              </Fallback>
            </PyRetry>
            <PyRetry name="Grasp the backrest" num_retries="{@config.grasp.grasp_retries}">
              <Sequence name="Grasp attempt">
                <SetGrippers name="Open" closed="false"/>
                <MoveArmsToPregrasp name="Pre-grasp" cls="chair"/>
                <LookAtObject name="Look at the chair"/>
                <AlignAndPerceive name="Align and perceive"/>
                <ReachGrasp name="Reach"/>
                <SetGrippers name="Close" closed="true"/>
                <GraspDetected name="Holding it?"/>
              </Sequence>
            </PyRetry>
            <PushChairToSlot name="Push to the slot"/>
            <SetGrippers name="Let go" closed="false"/>
            <RetractFromGrasp name="Retract"/>
            <BackAway name="Back away" distance="0.4"/>
            <UpdateLayout name="Update layout"/>
            <MoveArmsHome name="Arms home"/>
          </Sequence>
        </KeepRunningUntilFailure>
      </ReactiveFallback>
    </SafetyGuard>
  </BehaviorTree>
</root>
