"""A joint-acceleration limit as a compiled bound (planners.CompiledBounds): consecutive commands differ by
at most a dt per joint, in either simulation mode. The shield runs it in its compiled fast path and in the
batched vector env's filter, so a shield with it stays compiled.

    from examples.joint_acceleration import JointAccelerationLimit
    shield = Shield(robot, "rnn", dt=0.002, extra=[JointAccelerationLimit(robot, 40.0)])
"""

import numpy as np
from numba import njit

from planners import CompiledBounds
from planners.compiled_bounds import bounds_kernel, bounds_pack


@bounds_kernel("step")  # the pack's per-joint fields, by name
@njit(cache=True)
def acceleration_kernel(pack, q, last, has_last, lb, ub):
    """Narrow [lb, ub] in place to |qdot - last| <= step (last: the shield's previous command; after a reset,
    the measured velocity). Where that misses [lb, ub] the box wins (safety first), reduced to its point
    nearest the reachable interval."""
    if not has_last:
        return
    for j in range(q.shape[0]):
        lo, hi = last[j] - pack[j].step, last[j] + pack[j].step
        if hi < lb[j]:
            ub[j] = lb[j]
        elif lo > ub[j]:
            lb[j] = ub[j]
        else:
            lb[j], ub[j] = max(lb[j], lo), min(ub[j], hi)


class JointAccelerationLimit(CompiledBounds):
    """|qdot_k - qdot_(k-1)| <= a dt per joint (``acceleration`` a: one value or one per joint, rad/s^2)."""

    kernel = acceleration_kernel

    def __init__(self, robot, acceleration):
        super().__init__(robot.n)
        self.acceleration = np.broadcast_to(np.asarray(acceleration, dtype=float), (robot.n,)).copy()
        if not np.all(self.acceleration > 0):
            raise ValueError(f"acceleration must be positive (one value or one per joint), got {acceleration!r}")

    def pack(self, dt):
        return bounds_pack(acceleration_kernel, self.acceleration.shape[0], step=self.acceleration * dt)
