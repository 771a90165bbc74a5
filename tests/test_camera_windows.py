"""Window renders: part of an external camera's image, rendered alone (sim/cameras.py
``crop_intrinsics``, sim/view_geometry.py ``view_window``, sim/object_pipeline.py
``cut_by_window``)."""

import numpy as np
import pytest

from anticipate.perception.detector import Detection, SegmentationDetector
from anticipate.perception.tables import detect_tables
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scenario import load_scenario

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def lab():
    from anticipate.sim.sensor_network import SensorNetwork
    from anticipate.sim.world import SimWorld

    world = SimWorld(load_scenario("lab"))
    sn = SensorNetwork(world)
    for _ in range(24):
        world.step(8)
        sn.update()
    yield world, sn
    world.close()


def _frame(world, name, intrinsics):
    from anticipate.sim.cameras import render_rgbd

    cam = world.cameras[name]
    return render_rgbd(world.client, cam.pose, intrinsics, cam.near, cam.far, world.label_link,
                       label_id=world.label_id, frame_id="map", camera=name)


def test_crop_intrinsics_shifts_the_principal_point():
    from anticipate.sim.cameras import crop_intrinsics

    full = CameraIntrinsics.from_fov(640, 480, 60.0)
    win = crop_intrinsics(full, (100, 50, 300, 200))
    assert (win.width, win.height, win.fx, win.fy) == (200, 150, full.fx, full.fy)
    assert win.cx == pytest.approx(full.cx - 100) and win.cy == pytest.approx(full.cy - 50)
    with pytest.raises(ValueError):
        crop_intrinsics(full, (600, 0, 700, 100))


def test_window_render_is_the_window_of_the_whole_image(lab):
    from anticipate.sim.cameras import crop_intrinsics

    world, _ = lab
    full_i = world.cameras["cam_1"].intrinsics
    u0, v0, u1, v1 = 180, 140, 430, 330
    full = _frame(world, "cam_1", full_i)
    part = _frame(world, "cam_1", crop_intrinsics(full_i, (u0, v0, u1, v1)))
    assert part.rgb.shape == (v1 - v0, u1 - u0, 3)
    assert np.array_equal(part.segmentation, full.segmentation[v0:v1, u0:u1])
    assert np.count_nonzero(np.any(part.rgb != full.rgb[v0:v1, u0:u1], axis=2)) <= 0.001 * part.depth.size
    assert np.max(np.abs(part.depth - full.depth[v0:v1, u0:u1])) < 1e-3


def test_table_pose_from_its_window_matches_the_whole_image(lab):
    from anticipate.sim.cameras import crop_intrinsics
    from anticipate.sim.view_geometry import expected_area, view_window

    world, sn = lab
    track = next(t for t in sn.object_tracker.tracks if t.cls == "table" and t.confirmed)
    cams = world.cameras
    name = max(cams, key=lambda n: expected_area(cams[n], track, sn.cfg.table_top_thickness))
    window = view_window(cams[name], [track])
    assert window is not None, "a table 3-10 m away fits a window of the image"
    u0, v0, u1, v1 = window
    assert (u1 - u0) * (v1 - v0) < 0.5 * cams[name].intrinsics.width * cams[name].intrinsics.height
    detector = SegmentationDetector(classes=("table",))

    def pose(frame):
        dets = [d for d in detector.detect(frame) if d.object_hint == track.object_id]
        est = detect_tables(frame, dets, sn.cfg, sizes=sn.object_sizes)
        assert len(est) == 1
        return est[0].pose

    whole = pose(_frame(world, name, cams[name].intrinsics))
    part = pose(_frame(world, name, crop_intrinsics(cams[name].intrinsics, window)))
    assert np.hypot(*(whole[:2] - part[:2])) < 2e-3
    assert abs(np.degrees(np.angle(np.exp(1j * (whole[2] - part[2]))))) < 0.1


def test_detections_cut_by_an_inner_window_edge_are_dropped():
    from anticipate.sim.object_pipeline import cut_by_window

    image = CameraIntrinsics.from_fov(640, 480, 60.0)
    mask = np.zeros((100, 200), bool)
    inner = Detection(box=(0, 10, 50, 60), mask=mask, cls="table", score=1.0)
    inside = Detection(box=(5, 10, 50, 60), mask=mask, cls="table", score=1.0)
    # the window's left edge lies inside the image: the first detection goes on beyond it
    assert cut_by_window(inner, image, (100, 100, 300, 200))
    assert not cut_by_window(inside, image, (100, 100, 300, 200))
    # a window edge on the image border cuts nothing the whole image would not
    assert not cut_by_window(inner, image, (0, 100, 200, 200))
    bottom = Detection(box=(5, 10, 50, 99), mask=mask, cls="chair", score=1.0)
    assert cut_by_window(bottom, image, (0, 100, 200, 200))
    assert not cut_by_window(bottom, image, (0, 380, 200, 480))
