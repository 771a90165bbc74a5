# A shortened demo for tests/test_demo.py: one table carried with the co-carrier, one chair moved
# alone, the pickup areas a few metres from the layout area. Schema: docs/scenarios.md
name: demo_small
seed: 0
limits:
  time_s: 300
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[0.0, 0.0], [10.0, 0.0]]
    - [[10.0, 0.0], [10.0, 8.0]]
    - [[10.0, 8.0], [0.0, 8.0]]
    - [[0.0, 8.0], [0.0, 0.0]]
cameras:
  - {name: cam_1, position: [0.3, 7.7, 2.5], look_at: [3.0, 5.0, 0.3], fov: 60}
  - {name: cam_2, position: [5.0, 7.7, 2.5], look_at: [3.0, 5.0, 0.3], fov: 60}
  - {name: cam_3, position: [9.7, 0.3, 2.5], look_at: [7.0, 3.0, 0.3], fov: 60}
  - {name: cam_4, position: [9.7, 7.7, 2.5], look_at: [7.5, 4.5, 0.3], fov: 60}
  - {name: cam_5, position: [4.5, 0.3, 2.5], look_at: [6.5, 3.0, 0.3], fov: 60}
robot:
  model: tiago
  start: [5.0, 3.0, 3.14159265]
furniture:
  - {id: table_1, class: table, pose: [2.5, 5.6, 1.57079633]}
  - {id: chair_1, class: chair, pose: [8.5, 5.8, 0.0]}
areas:
  table_pickup: [[1.0, 4.0], [4.0, 4.0], [4.0, 7.5], [1.0, 7.5]]
  chair_pickup: [[7.6, 4.8], [9.6, 4.8], [9.6, 7.5], [7.6, 7.5]]
  layout: [[5.0, 0.5], [9.0, 0.5], [9.0, 4.0], [5.0, 4.0]]
slots:
  - {id: slot_t1, class: table, pose: [6.2, 2.3, 1.57079633]}
  - {id: slot_c1, class: chair, pose: [7.0, 2.3, 3.14159265]}
people:
  - id: operator
    role: co-carrier
    start: [2.5, 4.3, 1.57079633]
