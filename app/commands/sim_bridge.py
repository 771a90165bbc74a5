"""``anticipate sim-bridge``: serve the simulated lab over ROS 2, as the robot and the sensor
network would, so that ``anticipate run --backend ros2`` can be tried without a robot.

The PyBullet lab of ``--scenario`` publishes joint states, odometry, the ``map`` pose, the laser,
the head camera (rate-limited), the static map and the sensor network's scene model; it serves
Nav2's ``NavigateToPose`` action (and ``goal_pose``) with the lab's cost-map navigator, fed by the
laser and the backend's virtual obstacle cloud, ros2_control's ``FollowJointTrajectory`` action
of every controller (and their ``joint_trajectory`` topics) on the simulated joints, base commands
(stopped after ``controllers.cmd_vel_timeout`` without one) and the compliance service.
``/sim/ground_truth`` (JSON) is for the report's metrics only. The simulation is paced to
``--rtf-limit`` times real time (at most: on a loaded machine it may be slower) and ``/clock``
carries the simulated time, which stamps every message; ``anticipate run`` follows ``/clock``
when it sees it, so every timeout of the backend is in simulated time and a simulation slower than
real time stays consistent. ``--wall-clock`` stamps with the wall clock instead (no ``/clock``).
A line with the real-time factor is printed every ``--report-every`` seconds.

DDS discovery stays on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set) on the
domain ``--domain-id`` (default ``ROS_DOMAIN_ID`` or 0).
"""

from __future__ import annotations

import argparse
import os
import signal
import time

from anticipate.errors import UserError

__all__ = ["add_parser", "run", "domain_from_args", "prepare_ros2", "LOCKSTEP_TOPIC"]

LOCKSTEP_TOPIC = "/anticipate_robot/tree_snapshot"
"""The tick snapshots of ``anticipate run`` (its node is ``anticipate_robot``)."""


def add_parser(subparsers, name: str = "sim-bridge") -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help="serve the simulated lab over ROS 2 (robot + sensor network)",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="lab",
                   help="built-in name (lab, lab25, corner, carry) or a scenario YAML file (default: lab)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the scenario's)")
    p.add_argument("--config", default=None, help="YAML file overriding algorithm parameters")
    p.add_argument("--ros-config", default=None,
                   help="YAML file overriding topics, frames and joints (ros2_defaults.yaml)")
    p.add_argument("--rtf-limit", type=float, default=1.0,
                   help="largest simulated/wall time ratio; 0: as fast as possible (default: 1)")
    p.add_argument("--wall-clock", action="store_true",
                   help="stamp messages with the wall clock and publish no /clock (default: "
                        "/clock carries the simulated time and stamps follow it)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many simulated seconds (default: until Ctrl-C)")
    p.add_argument("--camera-rate", type=float, default=1.0,
                   help="head RGB-D frames per simulated second while the robot stands still "
                        "(default: 1; 0: none)")
    p.add_argument("--report-every", type=float, default=5.0,
                   help="wall seconds between real-time-factor lines (default: 5; 0: none)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS domain id (default: ROS_DOMAIN_ID or 0)")
    p.add_argument("--lockstep", action="store_true",
                   help="for evaluation: never run more than one tick period ahead of the last "
                        "tick that 'anticipate run' published, waiting for the first one too (as "
                        "in process, where the world waits for each tick); a real robot does not "
                        "wait")
    p.add_argument("--lockstep-start", type=float, default=None, metavar="SECONDS",
                   help="with --lockstep: run to this simulated instant (publishing nothing of the "
                        "robot before it), then hold there until the robot's first tick, so the "
                        "mission starts at that instant (default: held at the start; a waiting "
                        "robot's snapshots advance it)")
    p.add_argument("--no-cocarrier", action="store_true", help="leave the co-carrier person idle")
    p.add_argument("--gui", action="store_true", help="open the PyBullet GUI")
    p.set_defaults(func=run)
    return p


def domain_from_args(value: int | None) -> int:
    """The ROS domain id: the option, else ``ROS_DOMAIN_ID``, else 0 (a clear error if bad)."""
    if value is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if not text:
            return 0
        try:
            value = int(text)
        except ValueError:
            raise UserError(f"ROS_DOMAIN_ID={text!r} is not an integer") from None
    if not 0 <= value <= 232:
        raise UserError(f"ROS domain id {value} is outside 0..232")
    return value


def prepare_ros2(domain_arg: int | None) -> int:
    """Before a command touches DDS: discovery kept on this machine unless the environment says
    otherwise, the domain id resolved (:func:`domain_from_args`), and rclpy importable.

    Returns:
        The ROS domain id.

    Raises:
        UserError: A bad domain id, or rclpy / the message packages missing (what is missing).
    """
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = domain_from_args(domain_arg)
    from anticipate.robot.ros2.environment import check_rclpy

    reason = check_rclpy()
    if reason:
        raise UserError(reason)
    return domain


def run(args) -> int:
    from anticipate.config import load_config
    from anticipate.robot.ros2.config import load_ros2_config
    from anticipate.scenario import MAX_SEED, TIME_LIMIT_RANGE, load_scenario
    from anticipate.validation import check_number

    # every input is read and validated before DDS or the lab start
    config = load_config(args.config)
    ros = load_ros2_config(args.ros_config)
    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        check_number(args.seed, 0, MAX_SEED, where="--seed")
    if args.duration is not None:
        check_number(args.duration, 0.0, TIME_LIMIT_RANGE[1], where="--duration", unit="s")
    if args.lockstep_start is not None:
        if not args.lockstep:
            raise UserError("--lockstep-start needs --lockstep")
        check_number(args.lockstep_start, 0.0, TIME_LIMIT_RANGE[1], where="--lockstep-start", unit="s")
    domain = prepare_ros2(args.domain_id)
    from anticipate.sim.lab import build_lab
    from anticipate.sim.ros2.bridge import SimBridge

    lab = build_lab(scenario, config, seed=args.seed, gui=args.gui, cocarrier=not args.no_cocarrier)
    stop = {"now": False}

    def on_signal(signum, frame) -> None:
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        bridge = SimBridge(lab, config, ros, domain_id=domain, rtf_limit=args.rtf_limit,
                           sim_clock=not args.wall_clock, camera_rate=args.camera_rate,
                           report_every=args.report_every,
                           lockstep_topic=LOCKSTEP_TOPIC if args.lockstep else None,
                           lockstep_start=args.lockstep_start,
                           log=lambda line: print(line, flush=True))
    except Exception:
        lab.close()
        raise
    print(f"sim-bridge: scenario {lab.scenario.name}, ROS domain {domain}, "
          f"{'wall clock' if args.wall_clock else 'simulated time on /clock'}, "
          f"{'in lockstep with the ticks, ' if args.lockstep else ''}"
          f"real-time factor limit {args.rtf_limit:g}; Ctrl-C stops", flush=True)
    w0 = time.perf_counter()
    try:
        stats = bridge.run(duration=args.duration, should_stop=lambda: stop["now"])
    finally:
        bridge.close()
        lab.close()
    lat = sorted(stats.cmd_latency)
    lat_text = (f", base command latency median {1e3 * lat[len(lat) // 2]:.1f} ms" if lat else "")
    print(f"sim-bridge: stopped after {stats.sim_time:.1f} s simulated in "
          f"{time.perf_counter() - w0:.1f} s (real-time factor {stats.rtf:.2f}); "
          f"{stats.commands} base commands, {stats.goals} goals, {stats.trajectories}, "
          f"{stats.rejected} commands ignored"
          f"{lat_text}", flush=True)
    return 0
