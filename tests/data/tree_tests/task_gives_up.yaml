# A table task that fails on every attempt is given up after tree.task_attempts attempts; the
# mission then tries the chairs and, with nothing else to place, ends with the table task's own
# failure (not "nothing to place").
tree: mission
ticks: 10
unscripted: SUCCESS
real: [Nothing to place]
leaves:
  "Layout empty?": [FAILURE]
  "Chair slot and chair?": [FAILURE]
  Anticipate pickup pose:
    statuses: [FAILURE]
    writes: [{tick: 1, key: /mission/failure, value: no_person}, {tick: 2, key: /mission/failure, value: no_person}]
expect:
  - tick: 1
    status: {Table task attempts: RUNNING, Mission: RUNNING}
  - tick: 2
    status: {Table task attempts: FAILURE, Mission: FAILURE}
    blackboard: {/mission/failure: no_person}
    ran: [Table task attempts, Then chairs, "Chair slot and chair?", Nothing to place]
    not_ran: [Chair task]
