<?xml version="1.0" encoding="UTF-8"?>
<!-- The mission: fill the layout, tables first, then chairs; Algorithm 1 beside it; a safety guard
     (anticipate tree show mission; MissionBaseline is the baseline's, without Alg. 1 and with the
     touchscreen table task).

     The Parallel's status is the guarded arrangement's; Alg. 1 (ProjectPredictedPersons) ticks first
     on every tick and keeps the predicted persons in the cost map. The safety guard holds the
     mission while the robot's state is stale and fails with stale_state after
     tree.stale_state_abort; inside it the separation guard shows what the robot's
     speed-and-separation guard does to the base (clear, limiting, stopped). "Arrange layout"
     re-checks the layout on every tick: an empty layout ends the mission; else the next slot's
     task (each retried up to tree.task_attempts times, from the arms stowed), or
     no_object_for_slot (or the failed task's own reason).
     Blackboard inputs: anticipate.trees.mission.mission_blackboard. -->
<root BTCPP_format="4" main_tree_to_execute="Mission">
  <include path="table_task.xml"/>
  <include path="chair_task.xml"/>

  <BehaviorTree ID="Mission">
    <ParallelSuccessOnSelected name="Mission" selected="Safety guard" synchronise="false">
      <ProjectPredictedPersons name="Project predicted persons"/>
      <SafetyGuard name="Safety guard">
        <SeparationMonitor name="Separation guard">
          <ReactiveFallback name="Arrange layout">
            <LayoutEmpty name="Layout empty?"/>
            <KeepRunningUntilFailure name="Until the layout is empty">
              <Fallback name="Next slot">
                <Sequence name="Tables first">
                  <SlotAndObjectAvailable name="Table slot and table?" cls="table"
                                          area_key="{/mission/table_pickup_area}"/>
                  <PyRetry name="Table task attempts" num_failures="{@config.tree.task_attempts}">
                    <SubTree ID="TableTask"/>
                  </PyRetry>
                </Sequence>
                <SubTree ID="Chairs"/>
                <SubTree ID="NothingToPlace"/>
              </Fallback>
            </KeepRunningUntilFailure>
          </ReactiveFallback>
        </SeparationMonitor>
      </SafetyGuard>
    </ParallelSuccessOnSelected>
  </BehaviorTree>

  <BehaviorTree ID="MissionBaseline">
    <ParallelSuccessOnSelected name="Mission (baseline)" selected="Safety guard" synchronise="false">
      <SafetyGuard name="Safety guard">
        <SeparationMonitor name="Separation guard">
          <ReactiveFallback name="Arrange layout">
            <LayoutEmpty name="Layout empty?"/>
            <KeepRunningUntilFailure name="Until the layout is empty">
              <Fallback name="Next slot">
                <Sequence name="Tables first">
                  <SlotAndObjectAvailable name="Table slot and table?" cls="table"
                                          area_key="{/mission/table_pickup_area}"/>
                  <PyRetry name="Table task attempts" num_failures="{@config.tree.task_attempts}">
                    <SubTree ID="TableTaskBaseline"/>
                  </PyRetry>
                </Sequence>
                <SubTree ID="Chairs"/>
                <SubTree ID="NothingToPlace"/>
              </Fallback>
            </KeepRunningUntilFailure>
          </ReactiveFallback>
        </SeparationMonitor>
      </SafetyGuard>
    </ParallelSuccessOnSelected>
  </BehaviorTree>

  <BehaviorTree ID="Chairs">
    <Sequence name="Then chairs">
      <SlotAndObjectAvailable name="Chair slot and chair?" cls="chair" area_key="{/mission/chair_pickup_area}"/>
      <PyRetry name="Chair task attempts" num_failures="{@config.tree.task_attempts}">
        <SubTree ID="ChairTask"/>
      </PyRetry>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="NothingToPlace">
    <Fail name="Nothing to place" failure="no_object_for_slot"
          message="slots are left but no matching object is in a pickup area" defer_to_earlier="true"/>
  </BehaviorTree>
</root>
