"""A NavigateToPose client that knows nothing of this project: only rclpy and the generated
``nav2_msgs``, ``action_msgs`` and ``tf2_msgs`` types, as any ROS 2 program (or ``ros2 action
send_goal``) would.

``python outside_nav_client.py X Y THETA [X Y THETA ...]`` sends each goal in ``map`` to
``/navigate_to_pose`` in turn, waits for its result and prints one JSON line per goal: the goal,
the number of feedback messages, the first and last ``distance_remaining``, the final status
name, ``error_code``, ``error_msg``, and whether any project module was loaded; then one JSON line
``{"tf": [[parent, child], ...], "tf_static": [...]}`` of the transforms it received on ``/tf``
and on ``/tf_static`` (transient local, as tf2 subscribes it). Exit status 0 when every goal got a
result, 1 otherwise. ``tests/test_ros2_outside_client.py`` runs it against
``anticipate sim-bridge``; the domain comes from ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import json
import math
import sys
import time

import rclpy
from action_msgs.msg import GoalStatus
from nav2_msgs.action import NavigateToPose
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage

TIMEOUT = 120.0
"""Wall seconds for the server to appear and for each goal to end."""

STATUS = {GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED", GoalStatus.STATUS_ABORTED: "ABORTED",
          GoalStatus.STATUS_CANCELED: "CANCELED"}


def spin_until(node, done) -> bool:
    end = time.monotonic() + TIMEOUT
    while not done() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return bool(done())


def recorder(distances: list[float]):
    """A feedback callback appending each ``distance_remaining`` to ``distances``."""
    return lambda msg: distances.append(float(msg.feedback.distance_remaining))


def main(argv: list[str]) -> int:
    values = [float(v) for v in argv]
    goals = [values[i:i + 3] for i in range(0, len(values) - 2, 3)]
    rclpy.init()
    node = rclpy.create_node("outside_nav_client")
    client = ActionClient(node, NavigateToPose, "/navigate_to_pose")
    edges: dict[str, set[tuple[str, str]]] = {"tf": set(), "tf_static": set()}

    def collect(key: str):
        return lambda msg: edges[key].update((t.header.frame_id, t.child_frame_id) for t in msg.transforms)

    node.create_subscription(TFMessage, "/tf", collect("tf"), 100)
    node.create_subscription(TFMessage, "/tf_static", collect("tf_static"),
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    ok = spin_until(node, client.server_is_ready)
    for x, y, theta in goals if ok else []:
        goal = NavigateToPose.Goal()
        goal.pose.header.frame_id = "map"
        goal.pose.header.stamp = node.get_clock().now().to_msg()
        goal.pose.pose.position.x, goal.pose.pose.position.y = x, y
        goal.pose.pose.orientation.z, goal.pose.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
        distances: list[float] = []
        sent = client.send_goal_async(goal, feedback_callback=recorder(distances))
        if not spin_until(node, sent.done) or not sent.result().accepted:
            ok = False
            break
        result = sent.result().get_result_async()
        if not spin_until(node, result.done):
            ok = False
            break
        response = result.result()
        print(json.dumps({"goal": [x, y, theta], "feedback": len(distances),
                          "first_distance": distances[0] if distances else None,
                          "last_distance": distances[-1] if distances else None,
                          "status": STATUS.get(response.status, str(response.status)),
                          "error_code": int(response.result.error_code),
                          "error_msg": response.result.error_msg,
                          "project_loaded": any(m.split(".")[0] == "anticipate" for m in sys.modules)}),
              flush=True)
    ok = spin_until(node, lambda: edges["tf"] and edges["tf_static"]) and ok
    print(json.dumps({key: sorted(map(list, pairs)) for key, pairs in edges.items()}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
