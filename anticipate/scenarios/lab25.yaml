# The lab at the paper's scale: the room, furniture, areas and slots of `lab` (lab.yaml) with 25
# external cameras (the paper's sensor network: lab's 8, then 17 in a regular layout along the walls,
# on both faces of the occluding wall and two hanging over the floor; every point of the areas and
# the floor between them is seen by at least two, no wall between: `anticipate scenario check`) and
# 6 people: the co-carrier and 5 walkers on loops that keep out of the carrying lanes and the
# layout area (lab's two, two in the south-west, one in the north between them). `anticipate bench
# perf` subsets its cameras and adds or removes walkers for the sensor network's scaling figures.
# Units: m, rad (camera fov: degrees). Schema: docs/scenarios.md
name: lab25
seed: 0
limits:
  time_s: 900
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[0.0, 0.0], [20.0, 0.0]]
    - [[20.0, 0.0], [20.0, 12.0]]
    - [[20.0, 12.0], [0.0, 12.0]]
    - [[0.0, 12.0], [0.0, 0.0]]
  occluders:
    # A 2.4 m wall stub from the north wall: the robot drives past its end (8.5, 9.6) on the way
    # to the tables' north ends; people come round it. (Longer, the carried tables' paths from
    # the pickup area to the layout area would sweep the robot into its end.)
    - [[8.5, 12.0], [8.5, 9.6]]
cameras:
  - {name: cam_1, position: [0.3, 11.7, 2.5], look_at: [3.8, 8.2, 0.3], fov: 60}
  - {name: cam_2, position: [0.3, 4.2, 2.5], look_at: [3.8, 8.8, 0.3], fov: 60}
  - {name: cam_3, position: [8.3, 11.7, 2.5], look_at: [4.0, 8.3, 0.3], fov: 60}
  - {name: cam_4, position: [8.7, 11.7, 2.5], look_at: [10.5, 7.5, 0.3], fov: 60}
  - {name: cam_5, position: [8.0, 0.3, 2.5], look_at: [11.5, 3.8, 0.3], fov: 60}
  - {name: cam_6, position: [15.0, 7.8, 2.5], look_at: [11.5, 3.8, 0.3], fov: 60}
  - {name: cam_7, position: [19.7, 0.3, 2.5], look_at: [16.5, 3.8, 0.3], fov: 60}
  - {name: cam_8, position: [19.7, 11.7, 2.5], look_at: [15.5, 5.5, 0.3], fov: 60}
  - {name: cam_9, position: [2.5, 0.3, 2.5], look_at: [3.19, 4.75, 0.3], fov: 60}
  - {name: cam_10, position: [5.0, 0.3, 2.5], look_at: [7.42, 4.09, 0.3], fov: 60}
  - {name: cam_11, position: [11.0, 0.3, 2.5], look_at: [12.44, 4.56, 0.3], fov: 60}
  - {name: cam_12, position: [14.0, 0.3, 2.5], look_at: [12.08, 4.37, 0.3], fov: 60}
  - {name: cam_13, position: [17.0, 0.3, 2.5], look_at: [17.84, 4.72, 0.3], fov: 60}
  - {name: cam_14, position: [4.0, 11.7, 2.5], look_at: [3.71, 7.21, 0.3], fov: 60}
  - {name: cam_15, position: [11.5, 11.7, 2.5], look_at: [11.94, 7.22, 0.3], fov: 60}
  - {name: cam_16, position: [14.5, 11.7, 2.5], look_at: [13.24, 7.38, 0.3], fov: 60}
  - {name: cam_17, position: [17.0, 11.7, 2.5], look_at: [17.41, 7.22, 0.3], fov: 60}
  - {name: cam_18, position: [0.3, 0.3, 2.5], look_at: [4.14, 2.64, 0.3], fov: 60}
  - {name: cam_19, position: [0.3, 8.0, 2.5], look_at: [4.72, 8.82, 0.3], fov: 60}
  - {name: cam_20, position: [19.7, 4.0, 2.5], look_at: [15.2, 4.0, 0.3], fov: 60}
  - {name: cam_21, position: [19.7, 8.0, 2.5], look_at: [17.69, 3.98, 0.3], fov: 60}
  - {name: cam_22, position: [8.3, 9.8, 2.5], look_at: [3.94, 8.69, 0.3], fov: 60}
  - {name: cam_23, position: [8.7, 9.8, 2.5], look_at: [11.05, 5.96, 0.3], fov: 60}
  - {name: cam_24, position: [6.0, 4.5, 2.5], look_at: [3.89, 8.48, 0.3], fov: 60}
  - {name: cam_25, position: [15.0, 4.0, 2.5], look_at: [19.5, 4.0, 0.3], fov: 60}
robot:
  model: tiago
  start: [8.0, 4.0, 3.14159265]
furniture:
  # Tables stand with their long axis along y (theta = pi/2); table_1 and table_2 side by side,
  # 5 cm apart; table_3 slightly rotated.
  - {id: table_1, class: table, pose: [1.8, 8.8, 1.57079633]}
  - {id: table_2, class: table, pose: [2.65, 8.8, 1.57079633]}
  - {id: table_3, class: table, pose: [4.3, 8.7, 1.52]}
  - {id: table_4, class: table, pose: [5.8, 9.0, 1.57079633]}
  # Chairs face +x (backrest on their -x side, towards the layout area).
  - {id: chair_1, class: chair, pose: [17.5, 5.5, 0.0]}
  - {id: chair_2, class: chair, pose: [17.5, 2.8, 0.0]}
areas:
  table_pickup: [[0.8, 6.0], [6.8, 6.0], [6.8, 11.3], [0.8, 11.3]]
  chair_pickup: [[16.2, 1.0], [19.2, 1.0], [19.2, 7.0], [16.2, 7.0]]
  layout: [[9.5, 1.0], [15.0, 1.0], [15.0, 7.0], [9.5, 7.0]]
slots:
  # Two rows of two tables with room for a chair between them (1.6 m between neighbours, 1.9 m
  # between the rows), a chair at the outer table of each row facing it (paper Fig. 7). The
  # carries come from the pickup area to the north-west: a slot in another free slot's way is
  # filled after it (far slots first), so no table is carried past one already placed.
  - {id: slot_t1, class: table, pose: [10.2, 5.6, 1.57079633]}
  - {id: slot_t2, class: table, pose: [12.6, 5.6, 1.57079633]}
  - {id: slot_t3, class: table, pose: [10.2, 2.1, 1.57079633]}
  - {id: slot_t4, class: table, pose: [12.6, 2.1, 1.57079633]}
  - {id: slot_c1, class: chair, pose: [13.35, 5.6, 3.14159265]}
  - {id: slot_c2, class: chair, pose: [13.35, 2.1, 3.14159265]}
people:
  - id: operator
    role: co-carrier
    # Starts nearest to table_4: it takes the tables from east to west, so no carried table
    # sweeps through one still standing (each goes south-east to the layout area), and fills
    # the slots from the far end (a slot in another free slot's way after it).
    start: [6.3, 6.4, 1.57079633]
    params: {slot_choice: fill_order}
  - id: walker_1
    # Comes round the occluding wall's end and crosses the robot's way to the tables' north
    # ends; it keeps out of the carrying lanes and the layout area (people here do not walk
    # round furniture: they would push it).
    start: [11.0, 10.5, 3.14159265]
    start_time: 5.0
    loop: true
    waypoints:
      - {xy: [9.3, 9.2], speed: 1.2}
      - {xy: [7.2, 10.7], speed: 1.2, wait_s: 2.0}
      - {xy: [9.3, 9.2], speed: 1.0}
      - {xy: [11.0, 10.5], speed: 1.3, wait_s: 4.0}
  - id: walker_2
    start: [14.5, 8.8, 0.0]
    start_time: 2.0
    loop: true
    waypoints:
      - {xy: [18.5, 8.8], speed: 0.9}
      - {xy: [18.5, 10.8], speed: 0.9, wait_s: 1.5}
      - {xy: [14.5, 10.8], speed: 1.1}
      - {xy: [14.5, 8.8], speed: 1.1, wait_s: 3.0}
  - id: walker_3
    # The south-west, between the robot's start and the west wall: away from the carries (they go
    # south-east from the pickup area to the layout area).
    start: [1.2, 1.2, 0.0]
    start_time: 3.0
    loop: true
    waypoints:
      - {xy: [5.2, 1.2], speed: 1.0}
      - {xy: [5.2, 2.4], speed: 1.0, wait_s: 2.0}
      - {xy: [1.2, 2.4], speed: 1.2}
      - {xy: [1.2, 1.2], speed: 1.2, wait_s: 3.0}
  - id: walker_4
    # The north, between walker_1's loop and walker_2's, north of the carries' approach.
    start: [12.0, 11.2, 0.0]
    start_time: 1.0
    loop: true
    waypoints:
      - {xy: [13.6, 11.2], speed: 1.0}
      - {xy: [13.6, 9.6], speed: 0.9, wait_s: 2.5}
      - {xy: [12.0, 9.6], speed: 1.0}
      - {xy: [12.0, 11.2], speed: 1.1, wait_s: 2.0}
  - id: walker_5
    # Back and forth along the south-west's north edge, south of the pickup area.
    start: [1.2, 3.8, 0.0]
    start_time: 6.0
    loop: true
    turn_back: true
    waypoints:
      - {xy: [5.2, 3.8], speed: 1.1, wait_s: 1.5}
