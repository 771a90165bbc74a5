# A table task that fails once is started again (tree.task_attempts = 2), from the arms stowed.
tree: mission
ticks: 6
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  Wait for the person: [FAILURE, SUCCESS]
expect:
  - tick: 1
    status: {Table task: FAILURE, Table task attempts: RUNNING, Safety guard: RUNNING}
    ran: [Start table task, "Arms stowed?", Wait for the person]
    not_ran: [Anticipate pickup pose, Then chairs]
  - tick: 2
    status: {Table task: SUCCESS, Until the layout is empty: RUNNING}
    ran: [Start table task, Wait for the person, Anticipate pickup pose, Carry compliantly, Update layout]
