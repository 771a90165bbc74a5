# Navigation past an occluding wall (paper Table I, Fig. 6): the robot drives 11 m along a 3 m
# wide corridor; a 1.2 m wide side passage (x = 6.2-7.4) joins it from the north, hidden by the
# corridor's north wall (the occluder); a wider passage (x = 5.7-7.9) leaves it to the south, so
# the walk across the corridor may slant. A person walks down the north passage, close to its
# occluded side, and crosses the robot's path. The robot's laser (0.2 m high, corridor centre
# line) first sees them about when they step out of the passage; the cameras see into it all along.
# start_time 5.0 s makes the person step out when a robot driving 0.6 m/s from t = 0 is ~1.7 m
# before the crossing: a collision course. `anticipate bench nav` varies speed, angle and timing
# per seed (anticipate/bench/nav.py).
name: corner
seed: 0
limits:
  time_s: 60
room:
  thickness: 0.2
  height: 2.2
  walls:
    - [[0.0, 0.0], [5.6, 0.0]]        # corridor south wall, west part
    - [[8.0, 0.0], [13.0, 0.0]]       # corridor south wall, east part
    - [[7.5, 3.2], [13.0, 3.2]]       # corridor north wall, east part
    - [[0.0, 0.0], [0.0, 3.2]]        # west end
    - [[13.0, 0.0], [13.0, 3.2]]      # east end
    - [[7.5, 3.2], [7.5, 8.0]]        # north passage, east side
    - [[6.1, 8.0], [7.5, 8.0]]        # north passage, end
    - [[5.6, 0.0], [5.6, -4.0]]       # south passage, west side
    - [[8.0, 0.0], [8.0, -4.0]]       # south passage, east side
    - [[5.6, -4.0], [8.0, -4.0]]      # south passage, end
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
    avoid_robot: false            # a collision course: the robot must avoid them (Table I)
    start: [6.55, 5.2, -1.5361]
    start_time: 5.0
    waypoints:
      - {xy: [6.8, -2.0], speed: 1.2}
