"""``anticipate snapshot``: build a scenario's simulated lab, run it a little, save pictures.

Writes ``DIR/topdown.png`` (walls, areas, furniture, slots, cameras, robot, people and their
paths) and, per external camera, ``DIR/<camera>_rgb.png``, ``_depth.png`` (colour-mapped) and
``_seg.png`` (one colour per instance). The robot is added when the simulated robot module is
available; without it the world runs without a robot (with a warning).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from anticipate.app.provenance import provenance, stamp_picture

__all__ = ["add_parser", "run", "depth_to_color", "segmentation_to_color"]


def add_parser(subparsers, name: str = "snapshot") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="render a scenario: top-down plot and camera images",
                              description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="lab",
                   help="built-in name (lab, lab25, corner, carry) or a scenario YAML file (default: lab)")
    p.add_argument("--seconds", type=float, default=5.0,
                   help="simulated seconds to run before taking the pictures (default: 5)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--out", default="snapshot_out", help="output directory (default: snapshot_out)")
    p.add_argument("--cameras", default=None,
                   help="comma-separated camera names to render (default: all)")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI")
    p.set_defaults(func=run)
    return p


def depth_to_color(depth, max_depth: float | None = None):
    """``(H, W, 3)`` uint8 RGB of a metric depth image (turbo colour map; invalid pixels black)."""
    import numpy as np
    from matplotlib import colormaps

    d = np.asarray(depth, dtype=float)
    valid = np.isfinite(d) & (d > 0)
    if max_depth is None:
        max_depth = float(np.percentile(d[valid], 99)) if valid.any() else 1.0
    lo = float(d[valid].min()) if valid.any() else 0.0
    norm = np.clip((d - lo) / max(max_depth - lo, 1e-6), 0.0, 1.0)
    rgb = (colormaps["turbo"](norm)[..., :3] * 255).astype(np.uint8)
    rgb[~valid] = 0
    return rgb


def segmentation_to_color(seg):
    """``(H, W, 3)`` uint8 RGB with a fixed distinct colour per instance id (0 black)."""
    import colorsys

    import numpy as np

    seg = np.asarray(seg)
    out = np.zeros(seg.shape + (3,), dtype=np.uint8)
    for idx in np.unique(seg):
        if idx <= 0:
            continue
        h = (idx * 0.618033988749895) % 1.0
        r, g, b = colorsys.hsv_to_rgb(h, 0.65 + 0.35 * ((idx * 7) % 3) / 2.0, 0.95)
        out[seg == idx] = (int(r * 255), int(g * 255), int(b * 255))
    return out


def _try_add_robot(world):
    """The simulated robot (stepped by the world), or None with a warning when the robot module
    is not available or cannot build the scenario's robot."""
    try:
        from anticipate.sim.robot import SimRobot  # heavy (pybullet): imported when a robot is wanted
    except ImportError as exc:
        print(f"warning: no simulated robot ({exc}); running the world without a robot",
              file=sys.stderr)
        return None
    import inspect

    spec = world.scenario.robot
    wanted = {"config": world.config, "rng": world.rng, "label_fn": world.label_link,
              "label_id": world.label_id, "dt": world.dt}
    try:
        accepted = inspect.signature(SimRobot).parameters
        kwargs = {k: v for k, v in wanted.items() if k in accepted}
        robot = SimRobot(world.client, spec.model, spec.start, **kwargs)
    except Exception as exc:  # the robot is optional here: a broken robot must not stop a snapshot
        print(f"warning: cannot add the robot ({type(exc).__name__}: {exc}); running without it",
              file=sys.stderr)
        return None
    world.add_step_hook(robot.step)
    world.attach_robot(robot.body, robot.footprint_radius,
                       pose_fn=getattr(robot, "ground_truth_pose", None),
                       velocity_fn=getattr(robot, "measured_velocity", None))
    return robot


def _point_head_at_nearest_object(world, robot) -> None:
    """Turns the head toward the nearest piece of furniture so the head images show something."""
    import numpy as np

    from anticipate.geometry import inverse_transform_points

    pose = robot.ground_truth_pose()
    best = None
    for oid in world.object_bodies:
        xy = world.object_pose(oid)[:2]
        d = float(np.hypot(*(xy - pose[:2])))
        if best is None or d < best[0]:
            best = (d, xy)
    if best is not None:
        local = inverse_transform_points(pose, np.array([[best[1][0], best[1][1], 0.6]]))[0]
        robot.look_at_base(local)


def _write_frame(out: Path, name: str, frame, cost: float, record: dict) -> None:
    """Writes ``<name>_rgb.png``, ``_depth.png`` and ``_seg.png`` of one RGB-D frame."""
    import cv2

    images = {"rgb": frame.rgb, "depth": depth_to_color(frame.depth)}
    if frame.segmentation is not None:
        images["seg"] = segmentation_to_color(frame.segmentation)
    for kind, image in images.items():
        path = out / f"{name}_{kind}.png"
        cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        stamp_picture(path, record)
    seen = sorted({f"{c}:{o}" for c, o in frame.instance_labels.values() if c != "wall"})
    print(f"wrote {name}_rgb/_depth/_seg.png ({frame.intrinsics.width}x"
          f"{frame.intrinsics.height}, {cost * 1000:.0f} ms): {', '.join(seen) or 'nothing'}")


def run(args) -> int:
    import numpy as np

    from anticipate.errors import UserError
    from anticipate.scenario import MAX_SEED, TIME_LIMIT_RANGE, load_scenario
    from anticipate.validation import check_number

    check_number(args.seconds, 0.0, TIME_LIMIT_RANGE[1], where="--seconds", unit="s")
    if args.seed is not None:
        check_number(args.seed, 0, MAX_SEED, where="--seed")
    scenario = load_scenario(args.scenario)
    if args.cameras:
        names = [c.strip() for c in args.cameras.split(",") if c.strip()]
        known = [c.name for c in scenario.cameras]
        for n in names:
            if n not in known:
                raise UserError(f"--cameras: no camera {n!r} in {scenario.name} (known: {', '.join(known)})")
    else:
        names = [c.name for c in scenario.cameras]
    # the simulator only once the inputs are valid (importing pybullet prints a line)
    from anticipate.sim.topdown import save_topdown
    from anticipate.sim.world import SimWorld

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out: cannot create {out}: {exc.strerror}") from None

    world = SimWorld(scenario, gui=args.gui, seed=args.seed)
    record = provenance("anticipate.picture", scenario=scenario, scenario_name=scenario.name,
                        seed=world.seed, extra={"seconds": args.seconds})
    try:
        robot = _try_add_robot(world)
        has_robot = robot is not None
        paths: dict[str, list] = {pid: [] for pid in world.people}
        robot_path: list = []
        record_every = max(1, int(round(0.1 / world.dt)))
        total = int(round(args.seconds / world.dt))
        tty = sys.stdout.isatty()
        progress_s = 1.0 if tty else max(1.0, args.seconds / 10.0)
        progress_every = max(1, int(round(progress_s / world.dt)))
        if has_robot and hasattr(robot, "look_at_base"):
            _point_head_at_nearest_object(world, robot)
        t0 = time.perf_counter()
        for k in range(total):
            if k % record_every == 0:
                for pid, person in world.people.items():
                    paths[pid].append(person.pose()[:2])
                pose_now = world.robot_pose() if has_robot else None
                if pose_now is not None:
                    robot_path.append(pose_now[:2])
            world.step(1)
            if (k + 1) % progress_every == 0 or k + 1 == total:
                wall = time.perf_counter() - t0
                print(f"{'\r' if tty else ''}simulated {world.time:6.2f} / {args.seconds:.2f} s "
                      f"({world.time / max(wall, 1e-9):.1f}x real time)", end="" if tty else "\n",
                      flush=True)
        if total and tty:
            print()
        objects = {oid: world.object_pose(oid) for oid in world.object_bodies}
        people = {pid: person.pose() for pid, person in world.people.items()}
        robot_pose = world.robot_pose() if has_robot else None
        save_topdown(out / "topdown.png", scenario, objects=objects, people=people,
                     people_paths={k: np.asarray(v) for k, v in paths.items()},
                     robot_pose=robot_pose,
                     robot_path=np.asarray(robot_path) if robot_path else None,
                     title=f"{scenario.name} at t = {world.time:.1f} s"
                           + ("" if has_robot else " (no robot)"))
        stamp_picture(out / "topdown.png", record)
        print(f"wrote {out / 'topdown.png'}")
        for name in names:
            t = time.perf_counter()
            frame = world.render_camera(name)
            _write_frame(out, name, frame, time.perf_counter() - t, record)
        if has_robot and hasattr(robot, "render_head_camera"):
            t = time.perf_counter()
            frame = robot.render_head_camera(stamp=world.time)
            _write_frame(out, "head", frame, time.perf_counter() - t, record)
    finally:
        world.close()
    return 0
