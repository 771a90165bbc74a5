"""The simulated lab: building, stepping, ground truth, static map, cameras and their conventions."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from anticipate.config import Config
from anticipate.geometry import yaw_error_symmetric
from anticipate.perception.pointcloud import project_points
from anticipate.robot.interface import CameraIntrinsics, RGBDFrame
from anticipate.scenario import load_scenario, scenario_from_dict
from anticipate.sim.assets import chair_mesh, table_mesh
from anticipate.sim.cameras import ExternalCamera, render_rgbd
from anticipate.sim.view_geometry import look_at_pose
from anticipate.sim.world import SimWorld

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def lab():
    world = SimWorld(load_scenario("lab"))
    yield world
    world.close()


def test_lab_builds_with_furniture_at_its_poses(lab):
    s = lab.scenario
    assert set(lab.object_bodies) == {f.object_id for f in s.furniture}
    assert len(lab.wall_bodies) == len(s.walls)
    assert set(lab.people) == {q.person_id for q in s.people}
    assert set(lab.cameras) == {c.name for c in s.cameras}
    for f in s.furniture:
        pose = lab.object_pose(f.object_id)
        assert np.linalg.norm(pose[:2] - f.pose[:2]) < 0.005
        assert yaw_error_symmetric(pose[2], f.pose[2], 2 if f.cls == "table" else 1) < 0.01
        assert abs(lab.object_height(f.object_id)) < 0.005
        if f.cls == "table":
            assert 0.0 <= pose[2] < math.pi
    mass = sum(p.getDynamicsInfo(lab.object_bodies["table_1"], j, physicsClientId=lab.client)[0]
               for j in range(-1, p.getNumJoints(lab.object_bodies["table_1"], physicsClientId=lab.client)))
    assert mass == pytest.approx(15.0)


def test_step_runs_hooks_before_physics_and_advances_time():
    s = load_scenario("carry")
    with SimWorld(s) as w:
        seen = []
        w.add_step_hook(lambda dt: seen.append((dt, w.time)))
        t0 = w.time
        w.step(5)
        assert [t for _, t in seen] == pytest.approx([t0 + k * w.dt for k in range(5)])
        assert all(dt == w.dt for dt, _ in seen)
        assert w.time == pytest.approx(t0 + 5 * w.dt)


def test_furniture_stays_put_and_a_scripted_person_walks(lab):
    before = {oid: lab.object_pose(oid) for oid in lab.object_bodies}
    walker = lab.people["walker_2"]
    start = walker.pose().copy()
    lab.run(4.0)
    for oid, pose in before.items():
        assert np.linalg.norm(lab.object_pose(oid)[:2] - pose[:2]) < 0.005
    assert np.linalg.norm(walker.pose()[:2] - start[:2]) > 1.0, "walker_2 starts at 2 s"
    assert lab.people["operator"].arrived, "the co-carrier is idle until its policy drives it"


def test_deterministic_for_a_seed():
    s = load_scenario("corner")
    poses = []
    draws = []
    for _ in range(2):
        with SimWorld(s, seed=5) as w:
            w.run(5.0)
            poses.append(w.people["crosser"].keypoints())
            draws.append(w.rng.normal(size=3))
    assert np.array_equal(poses[0], poses[1])
    assert np.array_equal(draws[0], draws[1])


def test_ground_truth_scene_model(lab):
    gt = lab.ground_truth()
    assert gt.stamp == pytest.approx(lab.time)
    assert len(gt.persons) == 3 and all(q.keypoints.shape == (17, 3) for q in gt.persons)
    assert len({q.track_id for q in gt.persons}) == 3
    assert len(gt.objects_of_class("table")) == 4 and len(gt.objects_of_class("chair")) == 2
    t1 = gt.object("table_1")
    assert t1.size == (1.6, 0.8, 0.75) and 0.0 <= t1.pose[2] < math.pi
    assert gt.robot is None


def test_static_map_has_walls_and_occluders_only(lab):
    sm = lab.static_map(0.05)
    assert sm.resolution == 0.05
    assert sm.is_occupied([10.0, 0.0]) and sm.is_occupied([20.0, 6.0])
    assert sm.is_occupied([8.5, 10.0]), "the occluder"
    assert not sm.is_occupied([10.0, 6.0])
    assert not sm.is_occupied([1.8, 8.8]), "furniture is not static"
    assert not sm.is_occupied([8.5, 7.7]), "past the occluder's end"
    x0, x1, y0, y1 = sm.extent
    assert x0 < 0.0 and x1 > 20.0 and y0 < 0.0 and y1 > 12.0


def test_segmentation_labels_isolate_the_tabletop(lab):
    labels = lab.segmentation_labels()
    assert 0 not in labels
    by_label = {v: k for k, v in labels.items()}
    assert ("table", "table_1") in by_label and ("table_leg", "table_1") in by_label
    assert by_label[("table", "table_1")] != by_label[("table_leg", "table_1")]
    assert ("chair", "chair_1") in by_label and ("person", "walker_1") in by_label
    assert {c for c, _ in labels.values()} >= {"table", "table_leg", "chair", "person", "wall"}
    body = lab.object_bodies["table_2"]
    assert lab.label_link(body, -1) == ("table", "table_2")
    assert lab.label_link(body, 2) == ("table_leg", "table_2")
    assert lab.label_link(lab.floor_id, -1) is None


def test_external_camera_sees_the_tables(lab):
    frame = lab.render_camera("cam_1")
    assert isinstance(frame, RGBDFrame) and frame.frame_id == "map" and frame.camera == "cam_1"
    h, w = frame.rgb.shape[:2]
    assert frame.rgb.dtype == np.uint8 and frame.depth.dtype == np.float32
    assert frame.segmentation.dtype == np.int32 and frame.segmentation.shape == (h, w)
    assert (w, h) == (frame.intrinsics.width, frame.intrinsics.height)
    R = frame.camera_pose[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
    seen = set(frame.instance_labels.values())
    assert {("table", f"table_{k}") for k in range(1, 5)} <= seen
    all_labels = lab.segmentation_labels()
    for idx, label in frame.instance_labels.items():
        assert all_labels[idx] == label, "stable ids"
        assert np.any(frame.segmentation == idx)
    floor = frame.segmentation == 0
    assert np.all(frame.depth[~floor & (frame.depth > 0)] > 0.1)
    # Each tabletop mask lies where its ground-truth centre projects.
    tid = {v: k for k, v in frame.instance_labels.items()}[("table", "table_3")]
    rows, cols = np.nonzero(frame.segmentation == tid)
    centre = np.r_[lab.object_pose("table_3")[:2], 0.75]
    uv, z = project_points(centre[None], frame.intrinsics, frame.camera_pose)
    assert z[0] > 0
    assert cols.min() - 2 <= uv[0, 0] <= cols.max() + 2 and rows.min() - 2 <= uv[0, 1] <= rows.max() + 2


def test_look_at_pose_is_an_opencv_optical_frame():
    T = look_at_pose([0.0, 0.0, 2.5], [4.0, 0.0, 2.5])
    assert np.allclose(T[:3, 2], [1, 0, 0])    # z forward
    assert np.allclose(T[:3, 0], [0, -1, 0])   # x right (= -y of a camera looking along +x)
    assert np.allclose(T[:3, 1], [0, 0, -1])   # y down


@pytest.mark.parametrize("cx_shift,cy_shift", [(0.0, 0.0), (23.0, -17.0)])
def test_rendered_point_lands_on_its_projected_pixel(cx_shift, cy_shift):
    """A small sphere at a known 3D point appears at the pixel the intrinsics and camera pose
    predict, and the depth there is its distance along the optical axis (the conventions
    perception relies on: OpenCV optical frame, u = column, v = row, metric z-depth)."""
    client = p.connect(p.DIRECT)
    try:
        w, h = 160, 120
        base = CameraIntrinsics.from_fov(w, h, 60.0)
        intr = CameraIntrinsics(w, h, base.fx, base.fy, base.cx + cx_shift, base.cy + cy_shift)
        cam = look_at_pose([1.0, -2.0, 2.5], [4.0, 1.0, 0.5])
        radius = 0.06
        target = np.array([3.6, 0.2, 0.9])
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, rgbaColor=[1, 0, 0, 1], physicsClientId=client)
        sphere = p.createMultiBody(0.0, -1, vis, target.tolist(), physicsClientId=client)
        # A wall behind, perpendicular to the optical axis, 7 m away along it.
        wall_centre = cam[:3, 3] + 7.0 * cam[:3, 2]
        wall_half = [10.0, 10.0, 0.01]
        R = cam[:3, :3]
        quat = _quat_from_matrix(R)
        wvis = p.createVisualShape(p.GEOM_BOX, halfExtents=wall_half, rgbaColor=[0.5, 0.5, 0.5, 1],
                                   physicsClientId=client)
        wall = p.createMultiBody(0.0, -1, wvis, wall_centre.tolist(), quat, physicsClientId=client)
        labels = {sphere: ("person", "ball"), wall: ("wall", "back")}
        frame = render_rgbd(client, cam, intr, 0.1, 20.0, lambda b, _link: labels.get(b))
        uv, z = project_points(target[None], intr, cam)
        u, v = uv[0]
        ball_id = {lab: k for k, lab in frame.instance_labels.items()}[("person", "ball")]
        rows, cols = np.nonzero(frame.segmentation == ball_id)
        assert len(rows) > 5
        assert cols.mean() == pytest.approx(u, abs=0.75)
        assert rows.mean() == pytest.approx(v, abs=0.75)
        iu, iv = int(round(u)), int(round(v))
        assert frame.rgb[iv, iu, 0] > 150 and frame.rgb[iv, iu, 1] < 80
        # The sphere's near surface: centre depth minus at most its radius.
        assert z[0] - radius - 0.02 <= frame.depth[iv, iu] <= z[0] + 0.01
        # The wall: depth 7 m everywhere it is seen (z-depth, not ray length).
        wall_id = {lab: k for k, lab in frame.instance_labels.items()}[("wall", "back")]
        on_wall = frame.segmentation == wall_id
        assert on_wall.sum() > 0.5 * w * h
        assert np.allclose(frame.depth[on_wall], 7.0, atol=0.02)
        # Back-projecting a wall pixel with the depth lands on the wall plane.
        r, c = np.argwhere(on_wall)[len(np.argwhere(on_wall)) // 3]
        d = frame.depth[r, c]
        ray = np.array([(c - intr.cx) / intr.fx, (r - intr.cy) / intr.fy, 1.0]) * d
        world = cam[:3, :3] @ ray + cam[:3, 3]
        assert np.dot(world - wall_centre, cam[:3, 2]) == pytest.approx(0.0, abs=0.03)
    finally:
        p.disconnect(client)


def _quat_from_matrix(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat().tolist()


def test_render_without_labels_uses_the_worlds_registration(lab):
    cam = lab.cameras["cam_3"]
    small = CameraIntrinsics.from_fov(128, 96, cam.fov)
    frame = render_rgbd(lab.client, cam.pose, small, 0.1, 30.0, lambda: {})
    assert ("table", "table_1") in frame.instance_labels.values()
    ids = lab.segmentation_labels()
    assert all(ids[k] == v for k, v in frame.instance_labels.items())


def test_furniture_meshes_have_the_right_extents():
    m = table_mesh((1.6, 0.8, 0.75))
    lo, hi = m.bounds
    assert np.allclose(hi - lo, [1.6, 0.8, 0.75], atol=1e-6)
    assert lo[2] == pytest.approx(0.0) and np.allclose((lo + hi)[:2], 0.0)
    c = chair_mesh((0.5, 0.5, 0.9))
    lo, hi = c.bounds
    assert np.allclose(hi - lo, [0.5, 0.5, 0.9], atol=1e-6)


def test_external_camera_class_projects_like_the_frame():
    cam = ExternalCamera("c", [0.0, 0.0, 2.5], [3.0, 0.0, 0.0], 60.0, 64, 48)
    uv, z = cam.project(np.array([[3.0, 0.0, 0.0]]))
    assert np.allclose(uv[0], [cam.intrinsics.cx, cam.intrinsics.cy])
    assert z[0] == pytest.approx(math.hypot(3.0, 2.5))


def test_world_without_cameras_or_people():
    s = scenario_from_dict({"room": {"walls": [[[0, 0], [5, 0]], [[5, 0], [5, 5]]]},
                            "robot": {"start": [2, 2, 0]}})
    with SimWorld(s) as w:
        w.step(10)
        gt = w.ground_truth()
        assert gt.persons == [] and gt.objects == [] and w.cameras == {}


def test_snapshot_command_writes_the_pictures(tmp_path, capsys):
    from anticipate.app.cli import main

    out = tmp_path / "snap"
    rc = main(["snapshot", "--scenario", "corner", "--seconds", "0.5", "--out", str(out),
               "--cameras", "cam_passage,cam_west"])
    assert rc == 0
    for name in ("topdown.png", "cam_passage_rgb.png", "cam_passage_depth.png", "cam_passage_seg.png",
                 "cam_west_rgb.png", "head_rgb.png", "head_depth.png", "head_seg.png"):
        assert (out / name).stat().st_size > 1000, name
    assert not (out / "cam_east_rgb.png").exists()
    printed = capsys.readouterr().out
    assert "simulated" in printed and "person:crosser" in printed
    rc = main(["snapshot", "--scenario", "corner", "--seconds", "0", "--out", str(out),
               "--cameras", "nope"])
    assert rc == 2
    assert "--cameras: no camera 'nope'" in capsys.readouterr().err


def test_a_table_slides_only_when_pushed_hard():
    s = scenario_from_dict({"room": {"walls": [[[0, 0], [8, 0]], [[8, 0], [8, 8]]]},
                            "robot": {"start": [7, 7, 0]},
                            "furniture": [{"id": "t", "class": "table", "pose": [3, 3, 0]}]})
    with SimWorld(s) as w:
        body = w.object_bodies["t"]
        start = w.object_pose("t")

        def push(force: float, seconds: float) -> None:
            for _ in range(int(seconds / w.dt)):
                pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=w.client)
                p.applyExternalForce(body, -1, [force, 0.0, 0.0], pos, p.WORLD_FRAME,
                                     physicsClientId=w.client)
                w.step()

        push(40.0, 1.0)          # below mu * m * g = 0.5 * 15 * 9.81 = 74 N
        assert np.linalg.norm(w.object_pose("t")[:2] - start[:2]) < 0.005
        push(120.0, 1.0)
        assert w.object_pose("t")[0] - start[0] > 0.3
        assert abs(w.object_height("t")) < 0.01, "slides, does not tip"


def test_furniture_at_rest_sleeps_and_wakes_when_touched_or_woken():
    s = scenario_from_dict({"room": {"walls": [[[0, 0], [8, 0]], [[8, 0], [8, 8]]]},
                            "robot": {"start": [7, 7, 0]},
                            "furniture": [{"id": "t", "class": "table", "pose": [3, 3, 0]}]})
    with SimWorld(s) as w:
        body = w.object_bodies["t"]
        w.run(4.0)  # at rest long enough to fall asleep
        start = w.object_pose("t")

        def push(seconds: float) -> None:
            for _ in range(int(seconds / w.dt)):
                pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=w.client)
                p.applyExternalForce(body, -1, [150.0, 0.0, 0.0], pos, p.WORLD_FRAME,
                                     physicsClientId=w.client)
                w.step()

        push(0.5)  # an external force does not wake a sleeping body
        assert np.linalg.norm(w.object_pose("t")[:2] - start[:2]) < 1e-4
        w.wake_object("t")
        push(1.0)
        assert w.object_pose("t")[0] - start[0] > 0.3


def test_step_hooks_run_at_their_own_rate_with_the_elapsed_time():
    with SimWorld(load_scenario("carry")) as w:
        t0 = w.time
        every, slow = [], []
        w.add_step_hook(lambda dt: every.append((w.time, dt)))
        w.add_step_hook(lambda dt: slow.append((w.time, dt)), rate=60.0)
        n = int(round(1.0 / w.dt))  # one simulated second
        k = int(round(1.0 / (60.0 * w.dt)))  # physics steps per call at 60 Hz
        w.step(n)
        assert len(every) == n and all(dt == pytest.approx(w.dt) for _, dt in every)
        assert len(slow) == 60
        assert slow[0] == (t0, pytest.approx(w.dt))  # first call before the first step
        gaps = np.diff([t for t, _ in slow])
        assert np.allclose(gaps, k * w.dt)  # every k-th physics step
        assert all(dt == pytest.approx(k * w.dt) for _, dt in slow[1:])  # the time since the last
        # a rate at or above the physics rate runs every step; removal works for rated hooks
        fast = []
        hook = fast.append
        w.add_step_hook(hook, rate=1000.0)
        w.step(3)
        w.remove_step_hook(hook)
        w.step(3)
        assert len(fast) == 3


def test_physics_rate_comes_from_the_config_and_is_validated():
    import dataclasses

    from anticipate.config import ConfigError, apply_overrides
    from anticipate.sim.physics_rate import step_fraction

    scenario = load_scenario("carry")
    with SimWorld(scenario, config=apply_overrides(Config(), {"robot": {"physics_rate": 120.0}})) as w:
        assert w.dt == pytest.approx(1.0 / 120.0)
        assert p.getPhysicsEngineParameters(physicsClientId=w.client)["fixedTimeStep"] == \
            pytest.approx(1.0 / 120.0)
        w.step(12)
        assert w.time == pytest.approx(0.1)
    with SimWorld(scenario, dt=1.0 / 200.0) as w:  # an explicit dt wins
        assert w.dt == pytest.approx(1.0 / 200.0)
    for bad in (0.0, -120.0, math.inf, math.nan):
        cfg = dataclasses.replace(Config(), robot=dataclasses.replace(Config().robot, physics_rate=bad))
        with pytest.raises(ConfigError, match="physics_rate"):
            SimWorld(scenario, config=cfg)
    with pytest.raises(ConfigError):
        apply_overrides(Config(), {"robot": {"physics_rate": "fast"}})
    with pytest.raises(ValueError):
        SimWorld(scenario, dt=0.0)
    # a per-step fraction: the same share of an error left after a second at any step
    assert step_fraction(0.2, 1.0 / 240.0) == 0.2
    assert 1.0 - step_fraction(0.2, 1.0 / 120.0) == pytest.approx(0.8 ** 2)
    assert step_fraction(1.0, 1.0 / 60.0) == 1.0 and step_fraction(0.0, 1.0 / 60.0) == 0.0
