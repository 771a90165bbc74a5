# A co-carrier who lets go ends the carry (its failure named); the robot lets go of the table
# safely (stop, compliance off, open, retract, arms home) before the task reports it.
tree: mission
ticks: 3
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  Carry compliantly:
    statuses: [RUNNING, RUNNING, FAILURE]
    writes: [{tick: 3, key: /mission/failure, value: co_carrier_released}]
  Report the release: [FAILURE]
expect:
  - tick: 2
    status: {Carry compliantly: RUNNING, Carry or release: RUNNING}
    not_ran: [Release safely, Place table]
  - tick: 3
    ran: [Carry compliantly, Release safely, Let go of the table, Stop, Compliance off,
          "Open grippers: open", Retract, Arms home, Report the release]
    not_ran: [Place table, Update layout]
    blackboard: {/mission/failure: co_carrier_released}
