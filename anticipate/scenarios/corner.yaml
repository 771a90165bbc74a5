# Navigation past an occluding wall (paper Table I, Fig. 6): the robot drives 11 m along a 3 m
# wide corridor; a 1.2 m wide side passage crosses it at x = 6.2-7.4, hidden by the corridor's
# north wall (the occluder). A person walks down the passage, close to its occluded side, and
# crosses the robot's path. On a collision course the robot's laser (0.2 m high, corridor centre
# line) first sees the person only when they are ~0.4 m from leaving the passage: ~2.7 m away,
# 1.8-2.0 s before impact (at 1.0 resp. 0.6 m/s); the cameras see into the passage all along.
# start_time 5.0 s puts the crossing on the path of a robot driving 0.6 m/s from t = 0.
name: corner
seed: 0
limits:
  time_s: 60
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[0.0, 0.0], [6.1, 0.0]]        # corridor south wall, west part
    - [[7.5, 0.0], [13.0, 0.0]]       # corridor south wall, east part
    - [[7.5, 3.2], [13.0, 3.2]]       # corridor north wall, east part
    - [[0.0, 0.0], [0.0, 3.2]]        # west end
    - [[13.0, 0.0], [13.0, 3.2]]      # east end
    - [[7.5, 3.2], [7.5, 8.0]]        # north passage, east side
    - [[6.1, 8.0], [7.5, 8.0]]        # north passage, end
    - [[6.1, 0.0], [6.1, -4.0]]       # south passage, west side
    - [[7.5, 0.0], [7.5, -4.0]]       # south passage, east side
    - [[6.1, -4.0], [7.5, -4.0]]      # south passage, end
  occluders:
    - [[0.0, 3.2], [6.1, 3.2]]        # corridor north wall, west part: hides the passage
    - [[6.1, 3.2], [6.1, 8.0]]        # north passage, west side
cameras:
  - {name: cam_passage, position: [6.8, 7.7, 2.5], look_at: [6.8, 2.5, 0.3], fov: 70}
  - {name: cam_east, position: [12.7, 2.9, 2.5], look_at: [6.8, 1.6, 0.3], fov: 60}
  - {name: cam_west, position: [0.3, 0.3, 2.5], look_at: [6.8, 2.4, 0.3], fov: 60}
  - {name: cam_south, position: [6.8, -3.7, 2.5], look_at: [6.8, 2.2, 0.3], fov: 70}
robot:
  model: tiago
  start: [1.0, 1.6, 0.0]
  goal: [12.0, 1.6, 0.0]
people:
  - id: crosser
    start: [6.55, 6.6, -1.57079633]
    start_time: 5.0
    waypoints:
      - {xy: [6.55, -3.3], speed: 1.2}
