# A table the check after the release finds off its slot is not recorded as placed: the task
# fails (placement_off_slot) and its next attempt (tree.task_attempts) fetches the table again,
# checked again before the layout is updated.
tree: mission
ticks: 2
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  "Table on its slot?":
    statuses: [FAILURE, SUCCESS]
    writes:
      - {tick: 1, key: /mission/failure, value: placement_off_slot}
      - {tick: 1, key: /mission/dropped, value: {table_1: [7.5, 2.0, 0.3]}}
expect:
  - tick: 1
    status: {"Table on its slot?": FAILURE, Check the table: FAILURE, Place table: FAILURE,
             Table task: FAILURE, Table task attempts: RUNNING}
    ran: [Carry compliantly, Stop, Compliance off, "Open grippers: open", Retract,
          Back off the table, "Table on its slot?"]
    not_ran: [Update layout, Then chairs]
    blackboard: {/mission/failure: placement_off_slot}
  - tick: 2
    status: {Table task: SUCCESS, Until the layout is empty: RUNNING}
    ran: [Start table task, Wait for the person, Anticipate pickup pose, Carry compliantly,
          Back off the table, "Table on its slot?", Update layout]
