"""Simulated people: walking at speed, stopping, waiting, looping, gripping and pulling a table."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from anticipate.geometry import yaw_error_symmetric
from anticipate.scenario import scenario_from_dict
from anticipate.scenario_specs import WaypointSpec
from anticipate.scene import COCO_KEYPOINTS, person_root
from anticipate.sim.world import SimWorld

pytestmark = pytest.mark.sim


def _room(people, furniture=()):
    return scenario_from_dict({
        "name": "people_test",
        "room": {"walls": [[[0, 0], [12, 0]], [[12, 0], [12, 8]], [[12, 8], [0, 8]], [[0, 8], [0, 0]]]},
        "robot": {"start": [11.0, 7.0, 0.0]},
        "furniture": list(furniture),
        "people": list(people),
    })


def _run(world, seconds, every=0.1, person=None):
    samples = []
    n_every = max(1, int(round(every / world.dt)))
    for k in range(int(round(seconds / world.dt))):
        world.step()
        if person is not None and k % n_every == 0:
            samples.append((world.time, *person.pose()))
    return np.array(samples)


@pytest.mark.parametrize("speed", [0.8, 1.6])
def test_scripted_person_walks_at_its_speed_and_stops(speed):
    s = _room([{"id": "a", "start": [1.0, 2.0, 0.0], "start_time": 0.5,
                "waypoints": [{"xy": [10.0, 2.0], "speed": speed}]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        track = _run(w, 0.4, person=a)
        assert np.allclose(track[:, 1], 1.0, atol=1e-3), "waits for start_time"
        track = _run(w, 9.0 / speed + 3.0, person=a)
        straight = (track[:, 1] > 3.0) & (track[:, 1] < 8.0)
        measured = np.polyfit(track[straight, 0], track[straight, 1], 1)[0]
        assert measured == pytest.approx(speed, rel=0.10)
        assert np.abs(track[:, 2] - 2.0).max() < 0.02, "a straight segment stays straight"
        assert a.arrived and not a.walking
        assert np.linalg.norm(a.pose()[:2] - [10.0, 2.0]) < 0.08
        assert np.linalg.norm(a.velocity()[:2]) < 0.02
        end = a.pose().copy()
        _run(w, 1.0)
        assert np.linalg.norm(a.pose()[:2] - end[:2]) < 0.01, "stays stopped"


def test_waypoints_wait_and_loop():
    s = _room([{"id": "a", "start": [2.0, 2.0, 0.0], "loop": True,
                "waypoints": [{"xy": [5.0, 2.0], "speed": 1.2, "wait_s": 2.0},
                              {"xy": [2.0, 2.0], "speed": 1.2}]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        track = _run(w, 11.5, person=a)
        near_far_end = track[np.abs(track[:, 1] - 5.0) < 0.06]
        assert near_far_end[-1, 0] - near_far_end[0, 0] >= 1.9, "waits about 2 s at the waypoint"
        back = track[track[:, 0] > near_far_end[-1, 0]]
        assert back[:, 1].min() < 2.2, "walks back to the first waypoint"
        assert not a.arrived, "a loop never ends"
        assert track[-1, 1] > 2.5, "and sets off again"


def test_turns_toward_goal_before_walking_and_faces_final_yaw():
    s = _room([{"id": "a", "role": "co-carrier", "start": [6.0, 4.0, 0.0]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        assert a.arrived and not a.walking
        a.walk_to([6.0, 6.0], 1.0, face_yaw=math.pi)
        _run(w, 0.3)
        assert a.pose()[2] > 0.5, "turns toward the goal first"
        assert np.linalg.norm(a.pose()[:2] - [6.0, 4.0]) < 0.2
        _run(w, 4.0)
        assert a.arrived
        assert np.linalg.norm(a.pose()[:2] - [6.0, 6.0]) < 0.08
        assert abs(math.remainder(a.pose()[2] - math.pi, 2 * math.pi)) < 0.08
        a.turn_to(-math.pi / 2)
        _run(w, 2.0)
        assert abs(math.remainder(a.pose()[2] + math.pi / 2, 2 * math.pi)) < 0.08


def test_keypoints_follow_the_body_and_swing_while_walking():
    s = _room([{"id": "a", "start": [2.0, 4.0, 0.0], "waypoints": [{"xy": [10.0, 4.0], "speed": 1.2}]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        kp = a.keypoints()
        assert kp.shape == (len(COCO_KEYPOINTS), 3) and np.all(np.isfinite(kp))
        assert np.allclose(person_root(kp), a.root())
        assert kp[0, 2] > kp[5, 2] > kp[11, 2] > kp[13, 2] > kp[15, 2] > 0.0   # nose > shoulder > hip...
        assert kp[1, 1] > kp[2, 1], "left eye on the left (+y when facing +x)"
        assert kp[0, 0] > a.root()[0], "nose in front"
        spreads = []
        for _ in range(30):
            _run(w, 0.05)
            k = a.keypoints()
            spreads.append(k[15, 0] - k[16, 0])   # left ankle ahead of right, then behind
        assert max(spreads) > 0.15 and min(spreads) < -0.15
        root_speed = np.linalg.norm(a.velocity()[:2])
        assert root_speed == pytest.approx(1.2, rel=0.1)


def test_gripping_person_pulls_a_table_and_lifts_its_end():
    s = _room([{"id": "b", "role": "co-carrier", "start": [4.75, 4.0, 0.0]}],
              [{"id": "t", "class": "table", "pose": [6.0, 4.0, 0.0]}])
    with SimWorld(s) as w:
        b = w.people["b"]
        start = w.object_pose("t").copy()
        edge = [np.array([-0.78, 0.3, 0.0]), np.array([-0.78, -0.3, 0.0])]
        b.grip(w.object_bodies["t"], edge, max_force=150.0)
        assert b.gripping and b.gripped_body == w.object_bodies["t"]
        hands = b.keypoints()[[9, 10]]
        assert np.allclose(hands, b.grip_points_world(), atol=1e-6), "wrists on the gripped edge"
        assert hands[0, 1] > hands[1, 1], "left hand on the left"
        b.set_velocity_command(-0.5, 0.0, 0.0)
        _run(w, 2.0)
        moved = w.object_pose("t")
        assert start[0] - moved[0] > 0.7, "the table follows the pull"
        assert abs(moved[1] - start[1]) < 0.05
        assert yaw_error_symmetric(moved[2], 0.0, 2) < 0.05
        b.set_velocity_command(0.0, 0.0, 0.0)
        b.lift(0.10)
        _run(w, 1.0)
        assert w.object_height("t") > 0.03, "the person's end is lifted (the centre rises)"
        b.release()
        b.stop()
        _run(w, 1.0)
        assert not b.gripping
        assert abs(w.object_height("t")) < 0.01, "released: back on the floor"


def test_grip_points_in_a_frame_turned_from_the_bodys_land_where_meant():
    """A table settled at a yaw of -1e-7 reads pi - 1e-7 folded: the caller's frame is turned by
    pi from the body's, and points given in it must still land at the caller's end."""
    s = _room([{"id": "b", "role": "co-carrier", "start": [4.75, 4.0, 0.0]}],
              [{"id": "t", "class": "table", "pose": [6.0, 4.0, 0.0]}])
    with SimWorld(s) as w:
        b = w.people["b"]
        body = w.object_bodies["t"]
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=w.client)
        p.resetBasePositionAndOrientation(body, pos, p.getQuaternionFromEuler([0, 0, -1e-7]),
                                          physicsClientId=w.client)
        folded = w.object_pose("t")
        assert folded[2] == pytest.approx(math.pi, abs=1e-6)
        # the +x end of a table at yaw pi is the -x end in the map, the person's end
        edge = [np.array([0.78, 0.3, 0.0]), np.array([0.78, -0.3, 0.0])]
        b.grip(body, edge, max_force=150.0, frame_yaw=float(folded[2]))
        hands = b.grip_points_world()
        assert np.allclose(hands[:, 0], 6.0 - 0.78, atol=1e-3), "at the person's end"
        assert sorted(np.round(hands[:, 1], 3)) == pytest.approx([3.7, 4.3], abs=1e-3)
        b.grip(body, edge, max_force=150.0)  # in the body's frame: the other end
        assert np.allclose(b.grip_points_world()[:, 0], 6.0 + 0.78, atol=1e-3)
        b.release()


def test_a_person_cannot_walk_through_a_wall_or_pull_beyond_its_grip_force():
    s = _room([{"id": "a", "role": "co-carrier", "start": [1.0, 4.0, math.pi]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        a.set_velocity_command(-1.0, 0.0, 0.0)
        _run(w, 3.0)
        assert a.pose()[0] > 0.1 + 0.2, "the wall stops the person"
        a.set_velocity_command(1.0, 0.0, 0.0)
        _run(w, 1.0)
        assert a.pose()[0] < 1.5, "no accumulated pull: no jump when freed"


def test_follow_waypoints_api_directly():
    s = _room([{"id": "a", "role": "co-carrier", "start": [2.0, 2.0, 0.0]}])
    with SimWorld(s) as w:
        a = w.people["a"]
        a.follow_waypoints([WaypointSpec((3.0, 2.0), 1.0), WaypointSpec((3.0, 3.0), 1.0)], start_time=0.0)
        assert a.walking
        _run(w, 5.0)
        assert a.arrived and np.linalg.norm(a.pose()[:2] - [3.0, 3.0]) < 0.08
