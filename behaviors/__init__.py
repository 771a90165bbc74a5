"""py_trees leaf behaviors of the furniture-arrangement mission (one module per concept).

Leaves talk to the robot only through :class:`anticipate.robot.interface.RobotInterface` and call
the pure algorithms of :mod:`anticipate.control` and :mod:`anticipate.perception`; they never
import a backend. Blackboard keys: :class:`anticipate.behaviors.common.Keys`.
"""

from anticipate.behaviors.common import Fail, Keys, RobotBehaviour, Wait

__all__ = ["Fail", "Keys", "RobotBehaviour", "Wait"]
