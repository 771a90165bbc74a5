<?xml version="1.0" encoding="UTF-8"?>
<!-- One run of the collaborative carrying experiment (paper Sec. IV-B, Table II; anticipate bench
     carry): the mission's table task under the mission's safety and separation guards, as the
     mission runs it for one table slot, but the table task's own failure (co_carrier_released,
     ik_unreachable...) ends the run instead of the mission's search for another object. With
     anticipation Alg. 1 runs beside it (CarryExperiment); the baseline is the guarded
     touchscreen task alone (CarryExperimentBaseline). -->
<root BTCPP_format="4" main_tree_to_execute="CarryExperiment">
  <include path="table_task.xml"/>

  <BehaviorTree ID="CarryExperiment">
    <ParallelSuccessOnSelected name="Carry experiment" selected="Safety guard" synchronise="false">
      <ProjectPredictedPersons name="Project predicted persons"/>
      <SafetyGuard name="Safety guard">
        <SeparationMonitor name="Separation guard">
          <SubTree ID="TableTask"/>
        </SeparationMonitor>
      </SafetyGuard>
    </ParallelSuccessOnSelected>
  </BehaviorTree>

  <BehaviorTree ID="CarryExperimentBaseline">
    <SafetyGuard name="Safety guard">
      <SeparationMonitor name="Separation guard">
        <SubTree ID="TableTaskBaseline"/>
      </SeparationMonitor>
    </SafetyGuard>
  </BehaviorTree>
</root>
