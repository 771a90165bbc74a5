# Collaborative carrying (paper Table II): one table in the pickup area, one table slot 5.3 m
# away, a co-carrier and four cameras in an 11 x 7 m room. `anticipate bench carry` runs it with
# each co-carrier subject (anticipate/cocarrier_params.py SUBJECTS: subject_1, subject_2), with and without
# anticipation; without `params` here the person takes the co-carrier defaults.
name: carry
seed: 0
limits:
  time_s: 180
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[0.0, 0.0], [11.0, 0.0]]
    - [[11.0, 0.0], [11.0, 7.0]]
    - [[11.0, 7.0], [0.0, 7.0]]
    - [[0.0, 7.0], [0.0, 0.0]]
cameras:
  - {name: cam_1, position: [0.3, 0.3, 2.5], look_at: [4.0, 3.5, 0.3], fov: 60}
  - {name: cam_2, position: [0.3, 6.7, 2.5], look_at: [4.0, 3.5, 0.3], fov: 60}
  - {name: cam_3, position: [10.7, 0.3, 2.5], look_at: [7.0, 3.5, 0.3], fov: 60}
  - {name: cam_4, position: [10.7, 6.7, 2.5], look_at: [7.0, 3.5, 0.3], fov: 60}
robot:
  model: tiago
  start: [4.5, 5.6, -1.57079633]
furniture:
  - {id: table_1, class: table, pose: [2.5, 3.5, 0.0]}
areas:
  table_pickup: [[1.0, 2.0], [4.0, 2.0], [4.0, 5.0], [1.0, 5.0]]
  layout: [[6.0, 2.0], [9.6, 2.0], [9.6, 5.0], [6.0, 5.0]]
slots:
  - {id: slot_t1, class: table, pose: [7.8, 3.5, 0.0]}
people:
  - id: operator
    role: co-carrier
    start: [1.0, 3.5, 0.0]
