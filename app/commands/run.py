"""``anticipate run --backend ros2``: run the mission tree on a robot over ROS 2 (or on
``anticipate sim-bridge``) and write ``OUT/report.json``.

The layout and the pickup areas come from ``--layout`` (a YAML file with ``slots`` and ``areas``
as in a scenario) or else from ``--scenario``. Before the first tick the robot's state (odometry,
joint states, map pose) must arrive within ``--state-timeout`` s: otherwise one line names the
missing topics, the base is never commanded and the exit status is 2. Every tick is published as
JSON (``std_msgs/String``) on ``~/tree_snapshot`` (``/anticipate_robot/tree_snapshot``):
``{"tick", "time", "status", "tip", "nodes": [[name, status, feedback], ...]}`` of the nodes
that ran (``status`` ``WAITING`` and tick 0 while it waits for the robot before the first tick
and after the last). ``report.json`` has the same keys as ``anticipate demo``'s; the metrics that
need ground truth (true placement errors, clearance to people) are filled only when a simulator publishes
``/sim/ground_truth`` (``anticipate sim-bridge`` does), else they are null. Exit status: 0 when
the mission succeeded, 1 when it failed or timed out, 2 on bad input or missing state.

Before the first tick ``run`` checks the graph against what the mission subscribes, commands
and calls (:meth:`~anticipate.robot.ros2.backend.Ros2Robot.preflight`: publishers of the right
type and a compatible QoS, the controllers' and Nav2's action servers, the compliance service,
the TF frames, ``/clock``) and refuses to start, moving nothing, when a required one is missing
(``preflight: ...``, exit status 2). ``--preflight`` prints that check as one table and exits (0:
everything required is served, 2: not).

The tree is the built-in mission (``trees/xml/mission.xml``) or ``--tree FILE``, validated before
DDS starts (``FILE:LINE: problem``, exit status 2). With ``--reload`` a changed file replaces the
running tree between two ticks once no action is in progress, and an invalid one is a warning
that keeps the running tree (:mod:`anticipate.app.tree_reload`).

The tree is also published as py_trees_ros publishes it, for its tools:
``py_trees_ros_interfaces/msg/BehaviourTree`` on ``~/snapshots`` and the streams of the
``~/snapshot_streams/{open,close,reconfigure}`` services
(:mod:`anticipate.robot.ros2.snapshot_stream`).

``OUT/run.mcap`` records the run as ROS 2 messages (:mod:`anticipate.app.mcap_recording`: TF,
odometry, joint states, the map, the persons, the markers, the tree's snapshots; the cost map,
the plan and the simulator's ground truth are not on the robot's side and stay out);
``--no-mcap`` leaves it out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from anticipate.app.progress import Progress
from anticipate.app.provenance import provenance
from anticipate.errors import UserError
from anticipate.robot.model import TIAGO

__all__ = ["add_parser", "run", "layout_and_areas", "LatencyProbe",
           "resolve_ros_config", "sim_time_spin", "wait_for_fresh_state"]


def resolve_ros_config(value: str | None):
    """The :class:`Ros2Config` of ``--ros-config`` (``sim``: ``sim/ros2/sim_robot.yaml``, the
    simulated robot of ``anticipate sim-bridge``; None: the TIAGo++ defaults)."""
    from anticipate.robot.ros2.config import load_ros2_config

    if value == "sim":
        import anticipate.sim.ros2 as sim_ros2

        return load_ros2_config(Path(sim_ros2.__file__).parent / "sim_robot.yaml")
    return load_ros2_config(value)


def add_parser(subparsers, name: str = "run") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="run the mission tree on a robot over ROS 2",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--backend", choices=("ros2",), default="ros2", help="robot backend (ros2)")
    p.add_argument("--config", default=None, help="YAML file overriding algorithm parameters")
    p.add_argument("--ros-config", default=None,
                   help="YAML file overriding topics, frames and joints (ros2_defaults.yaml); "
                        "'sim' for the simulated robot of 'anticipate sim-bridge'")
    p.add_argument("--scenario", default=None,
                   help="scenario whose layout and areas to use (default: lab, unless --layout)")
    p.add_argument("--layout", default=None, help="YAML file with 'slots' and 'areas'")
    p.add_argument("--out", default="run_out", help="output directory (default: run_out)")
    p.add_argument("--max-time", type=float, default=None,
                   help="stop the mission after this many seconds of the robot's clock "
                        "(default: the scenario's limit, else 900)")
    p.add_argument("--baseline", action="store_true", help="the baseline without anticipation")
    p.add_argument("--tree", default=None, metavar="FILE",
                   help="a tree file (BT.CPP v4 XML) to run instead of the built-in mission")
    p.add_argument("--reload", action="store_true",
                   help="with --tree: reload the file when it changes, once no action is in progress")
    p.add_argument("--preflight", action="store_true",
                   help="check the topics, TF frames, action servers, controllers, compliance service "
                        "and clock the mission needs, print one table and exit; moves nothing")
    p.add_argument("--preflight-timeout", type=float, default=10.0,
                   help="longest wait for discovery before a requirement counts as missing (wall s)")
    p.add_argument("--state-timeout", type=float, default=None,
                   help="seconds to wait for the robot's state (default: ros config "
                        "behaviour.state_timeout)")
    p.add_argument("--scene-timeout", type=float, default=10.0,
                   help="seconds to wait for the first objects of the sensor network (default: 10)")
    p.add_argument("--urdf", default=None,
                   help="robot URDF for arm kinematics (default: the project's TIAGo++ model)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--use-sim-time", action="store_true",
                       help="follow /clock (default: when something publishes /clock, e.g. "
                            "'anticipate sim-bridge')")
    clock.add_argument("--wall-time", action="store_true", help="ignore /clock")
    p.add_argument("--record", default=None, help="also write a JSON-lines recording of every tick")
    p.add_argument("--no-mcap", dest="mcap", action="store_false",
                   help="do not write OUT/run.mcap (the run as ROS 2 messages)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS domain id (default: ROS_DOMAIN_ID or 0)")
    p.set_defaults(func=run)
    return p


def layout_and_areas(scenario: str | None, layout_file: str | None):
    """``(Layout, areas, scenario or None)`` from the layout file, else the scenario (default lab)."""
    from anticipate.scenario import load_layout_file, load_scenario

    if layout_file is not None:
        layout, areas = load_layout_file(layout_file)
        return layout, areas, None

    sc = load_scenario(scenario or "lab")
    return sc.layout(), sc.areas(), sc


class LatencyProbe:
    """Measures, on the robot's side, the wall time from the start of a tick to each command
    the backend publishes during that tick (base twist, Nav2 goal, joint trajectory).

    It wraps the backend's publishing methods (``_publish_cmd``, ``_publish_goal``,
    ``_send_trajectory``) of one :class:`~anticipate.robot.ros2.backend.Ros2Robot` instance; commands
    re-published by the backend's own timers between ticks are not counted.
    """

    def __init__(self, robot) -> None:
        self.samples: dict[str, list[float]] = {"cmd_vel": [], "goal": [], "trajectory": []}
        self.tick_ms: list[float] = []
        self._tick_start: float | None = None
        for attr, key in (("_publish_cmd", "cmd_vel"), ("_publish_goal", "goal"),
                          ("_send_trajectory", "trajectory")):
            original = getattr(robot, attr, None)
            if original is not None:
                setattr(robot, attr, self._wrap(original, key))

    def _wrap(self, fn, key: str):
        def timed(*args, **kwargs):
            out = fn(*args, **kwargs)
            if self._tick_start is not None:
                self.samples[key].append(time.perf_counter() - self._tick_start)
            return out
        return timed

    def pre_tick(self, tree) -> None:
        self._tick_start = time.perf_counter()

    def post_tick(self, tree) -> None:
        if self._tick_start is not None:
            self.tick_ms.append(1e3 * (time.perf_counter() - self._tick_start))
        self._tick_start = None

    def summary(self) -> dict:
        """Median / p95 / count per kind, ms."""
        import numpy as np

        out = {}
        for key, values in {**self.samples, "tick": [v / 1e3 for v in self.tick_ms]}.items():
            if values:
                v = 1e3 * np.asarray(values)
                out[key] = {"median_ms": round(float(np.median(v)), 3),
                            "p95_ms": round(float(np.percentile(v, 95)), 3), "n": int(v.size)}
        return out


def _snapshot(runner, tick: int) -> str:
    nodes = [[n.name, n.status.value, n.feedback_message] for n in runner.root.iterate()
             if n.id in runner.snapshot.visited]
    tip = runner.root.tip()
    return json.dumps({"tick": tick, "time": round(runner.robot.now(), 4),
                       "status": runner.root.status.value, "tip": tip.name if tip else None,
                       "nodes": nodes})


def _simulated_clock(robot, timeout: float | None) -> bool:
    """Whether the robot runs on a simulated clock: ``/clock`` is published (e.g. a bag played
    with ``--clock``), or the state is stamped far from the wall clock (a simulator's clock starts
    near 0). In the second case ``/clock``'s publisher may be discovered after the state arrived,
    so this waits for it (bounded)."""
    if robot.node.count_publishers("/clock") > 0:
        return True
    stamp = robot.subscriptions.odom[2]
    if abs(stamp - time.time()) < 3600.0:
        return False
    timeout = robot.ros.behaviour.state_timeout if timeout is None else timeout
    end = time.monotonic() + timeout
    while robot.node.count_publishers("/clock") == 0:
        if time.monotonic() >= end:
            from anticipate.robot.ros2.backend import Ros2TimeoutError

            raise Ros2TimeoutError(f"the robot's state is stamped at {stamp:.1f} s, a simulated clock, "
                                   f"but nothing publishes /clock within {timeout:.1f} s (or run with "
                                   "--wall-time). The base stays still.")
        robot.spin(0.05)
    return True


def run(args) -> int:
    from anticipate.app.commands.sim_bridge import prepare_ros2
    from anticipate.config import load_config
    from anticipate.scenario import TIME_LIMIT_RANGE
    from anticipate.trees import mission_blackboard, mission_tree
    from anticipate.validation import check_number

    # every input is read and validated before DDS starts
    if args.reload and args.tree is None:
        raise UserError("--reload reloads the file of --tree FILE: give one")
    if args.tree is not None and args.baseline:
        raise UserError("--baseline chooses the built-in mission's variant; a --tree file runs as it is")
    config = load_config(args.config)
    root = mission_tree(config, tree=args.tree, anticipation=not args.baseline)
    ros = resolve_ros_config(args.ros_config)
    layout, areas, scenario = layout_and_areas(args.scenario, args.layout)
    max_time = args.max_time if args.max_time is not None else (
        scenario.time_s if scenario is not None else 900.0)
    check_number(max_time, *TIME_LIMIT_RANGE, where="--max-time", unit="s")
    domain = prepare_ros2(args.domain_id)
    out = Path(args.out)

    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from anticipate.app.report import GroundTruthRecorder, build_report, write_report
    from anticipate.app.runner import MissionRunner
    from anticipate.app.tree_reload import TreeReloader
    from anticipate.robot.ros2.backend import Ros2Robot, Ros2TimeoutError
    from anticipate.robot.ros2.preflight import format_findings, raise_if_missing
    from anticipate.robot.ros2.snapshot_stream import SnapshotStreams
    from anticipate.sim.ros2.camera_feed import SEGMENTATION_TOPIC, SimCameraFeed
    from anticipate.sim.ros2.ground_truth import GROUND_TRUTH_TOPIC, parse_ground_truth

    kinematics = _kinematics(args.urdf, ros, config)
    robot = Ros2Robot(config, ros, kinematics=kinematics, domain_id=domain)
    if kinematics is not None:
        kinematics.torso = lambda: robot.joint_position("torso_lift_joint")
    runner = None
    mcap_recorder = None
    progress = None
    ticking = {"now": False}
    try:
        recorder = {"gt": GroundTruthRecorder(config.robot.radius)}

        def on_truth(msg: String) -> None:
            data = parse_ground_truth(msg.data)
            if data is not None:
                recorder["gt"].update(data)

        robot.node.create_subscription(String, GROUND_TRUTH_TOPIC, on_truth, 10)
        snapshots = robot.node.create_publisher(String, "~/tree_snapshot", 10)
        print(f"run: waiting for the robot's state on ROS domain {domain}", flush=True)
        robot.require_state(args.state_timeout)
        sim_time = args.use_sim_time or (not args.wall_time and _simulated_clock(robot, args.state_timeout))
        if sim_time:  # stamps and timeouts in simulated time: a slow simulator stays consistent
            robot.node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])
            robot.require_state(args.state_timeout)
            sim_spin = sim_time_spin(robot)

            def spin(duration: float) -> None:
                if not ticking["now"]:  # no tick: a snapshot of none keeps a lockstep bridge going
                    snapshots.publish(String(data=json.dumps(
                        {"tick": 0, "time": robot.now(), "status": "WAITING", "tip": None,
                         "nodes": []})))
                sim_spin(duration)

            robot.spin = spin  # type: ignore[method-assign]  # spins on the simulated clock
            if not wait_for_fresh_state(robot, args.state_timeout or robot.ros.behaviour.state_timeout):
                raise Ros2TimeoutError(f"the robot's state on {ros.topics.odom} is not fresh on the "
                                       "simulated clock (/clock): is the simulator paused? "
                                       "The base stays still.")
            print("run: following the simulated clock on /clock", flush=True)
        findings = robot.preflight(optional=[GROUND_TRUTH_TOPIC], sim_time=sim_time,
                                   timeout=args.preflight_timeout)
        if args.preflight:
            print(format_findings(findings), flush=True)
            failing = sum(f.failing for f in findings)
            print(f"run: preflight: {len(findings) - failing} of {len(findings)} served"
                  + (f", {failing} required missing" if failing else ": ready") + "; nothing moved",
                  flush=True)
            return 2 if failing else 0
        raise_if_missing(findings)
        if robot.node.count_publishers(SEGMENTATION_TOPIC) > 0:
            SimCameraFeed(robot)  # a simulator: its segmentation plays the onboard detector
        if len(layout) and not _wait_for_objects(robot, args.scene_timeout):
            print(f"run: warning: no objects from the sensor network on {ros.topics.objects} "
                  f"within {args.scene_timeout:.0f} s", file=sys.stderr, flush=True)

        def stamp(artifact: str) -> dict:
            return provenance(artifact, scenario=scenario, config=config,
                              scenario_name=None if scenario is None else scenario.name,
                              extra={"backend": "ros2", "layout": args.layout,
                                     "mode": "baseline" if args.baseline else "anticipation",
                                     "tree": args.tree or "mission", "reload": bool(args.reload)})

        # the mission's lines on stdout, the status line on stderr (live on a terminal)
        progress = Progress("run" if scenario is None else f"run {scenario.name}", sim_limit=max_time)
        runner = MissionRunner(root, robot, config,
                               mission_blackboard(layout, areas.get("table_pickup"),
                                                  areas.get("chair_pickup")),
                               record_path=args.record, on_event=progress.print,
                               record_header=stamp("anticipate.ticks"))
        if args.reload:  # before the probe's handler: a reload is no tick's latency
            reloader = TreeReloader(runner, args.tree, config=config, on_event=progress.print)
            runner.tree.add_pre_tick_handler(reloader.pre_tick)
        probe = LatencyProbe(robot)
        runner.tree.add_pre_tick_handler(probe.pre_tick)
        runner.tree.add_post_tick_handler(probe.post_tick)
        runner.tree.add_post_tick_handler(
            lambda tree: snapshots.publish(String(data=_snapshot(runner, runner.ticks))))
        tree_streams = SnapshotStreams(robot.node, runner.tree)  # py_trees_ros's, for its tools
        if args.mcap:
            from anticipate.app.mcap_recording.sources import ros2_sources
            from anticipate.app.mcap_recording.writer import McapRecorder

            mcap_recorder = McapRecorder(out / "run.mcap",
                                    ros2_sources(robot, ros, config, scenario=scenario, slots=layout.slots,
                                                 urdf=args.urdf or TIAGO.urdf),
                                    provenance=stamp("anticipate.mcap"), tick_rate=config.tree.tick_rate)
            mcap_recorder.attach(runner)
        recorder["gt"] = GroundTruthRecorder(config.robot.radius)  # the mission's own span
        progress.print(f"run: mission on {len(layout)} slots ({', '.join(s.slot_id for s in layout.slots)}), "
                       f"up to {max_time:.0f} s; tree snapshots on {snapshots.topic_name} "
                       f"(py_trees_ros: {tree_streams.default_topic})")
        mission_start = robot.now()
        ticking["now"] = True
        try:
            result = runner.run(max_time, on_tick=lambda t: progress.update(sim_time=t))
        except Ros2TimeoutError as exc:
            robot.stop_base()
            from anticipate.app.runner import RunResult

            result = RunResult("stale_state", str(exc), runner.ticks, 0.0, 0.0,
                               list(runner.result().placements), runner.stalls)
        ticking["now"] = False
        if mcap_recorder is not None:
            mcap_recorder.close()
        progress.close()
        robot.spin(0.3)  # the newest ground truth after the last placement
        gt = recorder["gt"]
        sim_elapsed = gt.sim_elapsed() if not sim_time else None
        report = build_report(result, None, slots=layout, ground_truth=gt.objects(),
                              clearance=gt.clearance, sim_time=sim_elapsed,
                              extra={"backend": "ros2", "ros_domain_id": domain, "sim_clock": bool(sim_time),
                                     "mission_start_s": round(mission_start, 3),
                                     "ground_truth_objects": gt.objects(),
                                     "ground_truth_robot": gt.robot_pose(),
                                     "latency": probe.summary(),
                                     "dropped_messages": dict(robot.dropped)})
        report["provenance"] = stamp("anticipate.report")
        if mcap_recorder is not None:
            report["mcap"] = mcap_recorder.summary()
        path = write_report(out / "report.json", report)
        print(f"run: {result.status}; report in {path}", flush=True)
        return 0 if result.status == "success" else 1
    finally:
        if progress is not None:
            progress.close()
        if mcap_recorder is not None:
            mcap_recorder.close()
        if runner is not None:
            runner.close()
        robot.close()


def wait_for_fresh_state(robot, timeout: float, max_age: float = 0.2) -> bool:
    """Spins until the robot's pose is at most ``max_age`` s old on its own clock (after switching
    to simulated time, state received before the first ``/clock`` is stamped on the old clock)."""
    end = time.monotonic() + max(timeout, 0.0)
    while True:
        try:
            state = robot.state()
            now = robot.now()
            if now > 0 and now - state.pose_stamp <= max_age:  # 0: no /clock yet
                return True
        except UserError:
            pass
        if time.monotonic() >= end:
            return False
        robot.spin(0.02)


def sim_time_spin(robot, wall_factor: float = 20.0, poll: float = 0.005, clock_timeout: float = 15.0):
    """A ``spin(duration)`` for ``robot`` that runs its executor until ``duration`` seconds of the
    robot's (simulated) clock passed, as the robot interface defines ``spin``; the backend's own
    ``spin`` counts wall seconds, which at a real-time factor other than 1 would tick the tree at
    another rate of simulated time. Bounded by ``wall_factor * duration`` wall seconds (at least
    0.5 s) so a stopped simulator cannot hang one call.

    Raises:
        Ros2TimeoutError: ``/clock`` has not advanced for ``clock_timeout`` wall seconds (the
            simulator stopped or died): on a frozen clock every state looks fresh and no
            timeout of the tree would ever fire.
    """
    from anticipate.robot.ros2.backend import Ros2TimeoutError

    original = robot.spin
    progress = {"clock": robot.now(), "wall": time.monotonic()}

    def spin(duration: float) -> None:
        if not (duration > 0 and math.isfinite(duration)):
            return
        end = robot.now() + duration
        wall_end = time.monotonic() + max(wall_factor * duration, 0.5)
        # a clock at the end instant may read a nanosecond short of it (stamps are integer ns):
        # in lockstep the simulator waits there for the next tick, so do not wait for more
        while robot.now() < end - 1e-6 and time.monotonic() < wall_end:
            original(poll)
        now, wall = robot.now(), time.monotonic()
        if now > progress["clock"]:
            progress.update(clock=now, wall=wall)
        elif wall - progress["wall"] > clock_timeout:
            raise Ros2TimeoutError(f"/clock has not advanced for {wall - progress['wall']:.0f} s "
                                   f"(stuck at {now:.2f} s): is the simulator still running?")

    return spin


def _kinematics(urdf: str | None, ros, config):
    """Pinocchio arm kinematics per arm (None with a warning when the URDF does not fit)."""
    from anticipate.robot.ros2.arm_kinematics import PerArmKinematics

    try:
        from anticipate.control.kinematics import ArmKinematics
    except ImportError as exc:
        print(f"run: warning: no arm kinematics ({exc}): Cartesian motions will fail",
              file=sys.stderr)
        return None
    path = TIAGO.urdf if urdf is None else Path(urdf)
    if not path.is_file():
        raise UserError(f"--urdf {path}: no such file")
    g = config.grasp
    solvers = {}
    for arm in ros.joints.arms:
        try:
            solvers[arm] = ArmKinematics(path, arm, torso=config.robot.torso_height,
                                         ik_tolerance=g.ik_tolerance, ik_max_iters=g.ik_max_iters,
                                         ik_damping=g.ik_damping, seed=7)
        except ValueError as exc:
            raise UserError(f"--urdf {path}: {exc}") from None
    return PerArmKinematics(solvers)


def _wait_for_objects(robot, timeout: float) -> bool:
    end = time.monotonic() + max(timeout, 0.0)
    while True:
        if robot.scene_model().objects:
            return True
        if time.monotonic() >= end:
            return False
        robot.spin(0.05)
