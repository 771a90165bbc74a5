# One chair moved alone in a small room, for the hand-written chair-only mission
# (tests/data/chair_only_mission.xml, tests/test_demo.py). Schema: docs/scenarios.md
name: chair_small
seed: 0
limits:
  time_s: 200
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[4.0, 0.0], [10.0, 0.0]]
    - [[10.0, 0.0], [10.0, 8.0]]
    - [[10.0, 8.0], [4.0, 8.0]]
    - [[4.0, 8.0], [4.0, 0.0]]
cameras:
  - {name: cam_2, position: [5.0, 7.7, 2.5], look_at: [7.0, 5.0, 0.3], fov: 60}
  - {name: cam_3, position: [9.7, 0.3, 2.5], look_at: [7.0, 3.0, 0.3], fov: 60}
  - {name: cam_4, position: [9.7, 7.7, 2.5], look_at: [7.5, 4.5, 0.3], fov: 60}
  - {name: cam_5, position: [4.5, 0.3, 2.5], look_at: [6.5, 3.0, 0.3], fov: 60}
robot:
  model: tiago
  start: [5.5, 3.0, 0.0]
furniture:
  - {id: chair_1, class: chair, pose: [8.5, 5.8, 0.0]}
areas:
  chair_pickup: [[7.6, 4.8], [9.6, 4.8], [9.6, 7.5], [7.6, 7.5]]
  layout: [[5.0, 0.5], [9.0, 0.5], [9.0, 4.0], [5.0, 4.0]]
slots:
  - {id: slot_c1, class: chair, pose: [7.0, 2.3, 3.14159265]}
