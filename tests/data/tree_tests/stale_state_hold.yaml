# While the robot's state is stale the safety guard holds the mission (RUNNING, nothing below it
# ticks, the base stopped); when the state is fresh again the mission goes on.
tree: mission
ticks: 80
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  Wait for the person: [RUNNING]
stale_state: [5, 40]
expect:
  - tick: 3
    ran: [Safety guard, Arrange layout, Wait for the person]
  - tick: 30
    status: {Safety guard: RUNNING, Mission: RUNNING}
    ran: [Safety guard]
    not_ran: [Arrange layout, Wait for the person]
  - tick: 60
    ran: [Safety guard, Arrange layout, Wait for the person]
