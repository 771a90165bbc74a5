# The person lets go mid-carry: the robot lets go safely and the task fails (co_carrier_released)
# with the table set down before its slot (/mission/dropped); the next attempt fetches it again:
# the person waited for, Alg. 2, the grasp, the carry, the place and its check, the layout update.
tree: mission
ticks: 2
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  Carry compliantly:
    statuses: [FAILURE, SUCCESS]
    writes: [{tick: 1, key: /mission/failure, value: co_carrier_released}]
  Report the release:
    statuses: [FAILURE]
    writes: [{tick: 1, key: /mission/dropped, value: {table_1: [7.5, 2.0, 0.3]}}]
expect:
  - tick: 1
    status: {Table task: FAILURE, Table task attempts: RUNNING}
    ran: [Carry compliantly, Release safely, "Open grippers: open", Arms home, Report the release]
    not_ran: [Place table, "Table on its slot?", Update layout]
    blackboard: {/mission/failure: co_carrier_released, /mission/dropped: {table_1: [7.5, 2.0, 0.3]}}
  - tick: 2
    status: {Table task: SUCCESS}
    ran: [Start table task, "Arms stowed?", Wait for the person, Anticipate pickup pose,
          "Grasp table: attempt", Carry compliantly, Place table, "Table on its slot?", Update layout]
    not_ran: [Release safely]
