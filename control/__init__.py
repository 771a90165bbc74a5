"""Pure control: the paper's algorithms and the controllers the robot runs, one module per concept.

Nothing here imports a backend, a behavior or a tree: only numpy, scipy, ruckig, pinocchio, the
ground floor of :mod:`anticipate` and :mod:`anticipate.robot.interface`. Algorithm 1 is
:func:`anticipate.control.anticipation.anticipatory_cost_points`, Algorithm 2
:func:`anticipate.control.pickup.anticipate_pickup_pose`, Algorithm 3
:func:`anticipate.control.carry.compliant_carry_velocity`.
"""

__all__: list[str] = []
