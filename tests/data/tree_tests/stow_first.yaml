# Every task first stows the arms when they are not stowed: stop, compliance off, let go, retract,
# arms home; then the task goes on.
tree: mission
ticks: 1
unscripted: SUCCESS
leaves:
  "Layout empty?": [FAILURE]
  Arms stowed?: [FAILURE]
expect:
  - tick: 1
    ran: [Start table task, "Arms stowed?", Stow the arms, Stop, Compliance off,
          "Let go of anything held: open", Retract, "Arms home: move", Wait for the person]
