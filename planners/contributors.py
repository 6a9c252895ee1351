"""The parts a QP is composed of (problem.py): each adds bounds, rows or objective terms at a state.

A contributor has a ``phase`` (BOUNDS, ROWS or OBJECTIVE), the number of rows it may add
(``eq_capacity``, ``ineq_capacity``) and ``apply(builder, state, dt)``; for the fast path
(``ProblemBuilder.box_if_free``) it may also answer ``narrow_box`` (bounds and rows) or ``box_optimum``
(an objective term), without composing the problem. Adding a constraint to every
planner and shield is one such class (docs/planners.md, "Adding a constraint"); a bound that subclasses
``CompiledBounds`` hands the shield a compiled kernel too (compiled_bounds.py), so the shield stays
compiled. The hot ones fill the builder's
buffers in numba, so a tick allocates nothing; the collision rows' kernels are in collision_kernels.py.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numba import njit

from dualarm_env.robots import RobotSpec
from dualarm_env.world import FACE_ROWS, _world_candidates, _world_rows
from dualarm_env.world import _speed_bounds as _point_speed_bounds
from planners.collision_kernels import (
    _collision_candidates,
    _collision_rows,
    _screen_by_reach,  # noqa: F401 (re-exported: where callers found it)
    joint_point_lengths,
)
from planners.compiled_bounds import CompiledBounds, bounds_kernel, bounds_pack
from planners.parameters import parameters_of
from planners.problem import COLLISION_METRICS, OBJECTIVE, Contributor


# --- objective terms -------------------------------------------------------------------------------
class NearestVelocity(Contributor):
    """``weight/2 ||qdot - target||^2``: the paper's minimum-norm objective (11a) with target 0, the
    shield's nearest safe velocity to an action with target a (``set_target`` each call)."""

    phase = OBJECTIVE

    def __init__(self, n: int, target=None, weight: float = 1.0):
        if not (np.isfinite(weight) and weight > 0):
            raise ValueError(f"weight must be positive, got {weight!r}")
        self.n, self.weight = n, float(weight)
        self.target = np.zeros(n)
        if target is not None:
            self.set_target(target)

    def set_target(self, target):
        target = np.asarray(target, dtype=float)
        if target.shape != (self.n,):
            raise ValueError(f"target must have shape ({self.n},), got {target.shape}")
        self.target[:] = target

    def apply(self, builder, state, dt):
        _add_nearest(builder.H, builder.c, self.weight, self.target)

    def box_optimum(self, lb, ub, out):
        """clip(target, lb, ub), whatever the weight."""
        _clip_into(self.target, lb, ub, out)
        return True


@njit(cache=True)
def _clip_into(x, lb, ub, out):
    for j in range(x.shape[0]):
        out[j] = min(max(x[j], lb[j]), ub[j])


@njit(cache=True)
def _add_nearest(H, c, weight, target):
    for j in range(H.shape[0]):
        H[j] += weight
        c[j] -= weight * target[j]


class SecondaryObjective(Contributor):
    """A self-motion preference ``-weight * grad h(q)^T qdot`` (the redundancy's "secondary target"):
    ``gradient(state) -> (n,)`` is grad h at the state. With the tracking rows binding, it moves the
    optimum by weight * (projection of grad h onto their null space). Weight 0 (default) leaves the
    paper's objective unchanged."""

    phase = OBJECTIVE

    def __init__(self, gradient, weight: float = 0.0):
        if not callable(gradient):
            raise TypeError(f"gradient must be a callable state -> (n,) array, got {gradient!r}")
        if not np.isfinite(weight):
            raise ValueError(f"weight must be finite, got {weight!r}")
        self.gradient, self.weight = gradient, float(weight)

    def apply(self, builder, state, dt):
        if self.weight != 0.0:
            g = np.asarray(self.gradient(state), dtype=float)
            if g.shape != builder.c.shape:
                raise ValueError(f"gradient must return shape {builder.c.shape}, got {g.shape}")
            builder.c -= self.weight * g


# --- bounds ----------------------------------------------------------------------------------------
@njit(cache=True)
def _escape_bounds(q, q_lower, q_upper, qdot_max, alpha, lb, ub):
    for j in range(q.shape[0]):
        v = qdot_max[j]
        lo = min(max(alpha[j] * (q_lower[j] - q[j]), -v), v)
        hi = min(max(alpha[j] * (q_upper[j] - q[j]), -v), v)
        lb[j] = max(lb[j], min(lo, hi))
        ub[j] = min(ub[j], max(lo, hi))


@bounds_kernel("q_lower", "q_upper", "qdot_max", "alpha")
@njit(cache=True)
def _escape_kernel(pack, q, last, has_last, lb, ub):
    _escape_bounds(q, pack.q_lower, pack.q_upper, pack.qdot_max, pack.alpha, lb, ub)


class EscapeVelocityLimit(CompiledBounds):
    """Eq. (10): qdot_r^- = max(qdot^-, alpha (q^- - q)), qdot_r^+ = min(qdot^+, alpha (q^+ - q)).

    Outside a limit the bound points back inside at up to the velocity limit, so lb <= ub always. The
    sampled bound q_{k+1} - q^+ <= (1 - alpha dt)(q_k - q^+) keeps the limit when alpha dt <= 1.
    ``alpha`` is one gain or one per joint (the shield's dynamic mode lowers it where a motor is slow).
    """

    kernel = _escape_kernel
    uses_last = False

    def __init__(self, robot: RobotSpec, alpha, limits=None):
        super().__init__(robot.n)
        alpha = np.broadcast_to(np.asarray(alpha, dtype=float), (robot.n,)).copy()
        if not (np.all(np.isfinite(alpha)) and np.all(alpha > 0)):
            raise ValueError(f"alpha must be positive (one value or one per joint), got {alpha!r}")
        self.q_lower, self.q_upper, self.qdot_max = robot.limits
        if limits is not None:  # (q_lower, q_upper) inside the robot's (the shield's dynamic mode: its margin)
            self.q_lower, self.q_upper = (np.array(v, dtype=float) for v in limits)
        self.alpha = alpha

    def pack(self, dt):
        return bounds_pack(_escape_kernel, self.alpha.shape[0], q_lower=self.q_lower, q_upper=self.q_upper,
                           qdot_max=self.qdot_max, alpha=self.alpha)

    def bounds(self, q):
        """(lb, ub) of eq. (10) alone at joint angles q."""
        lb, ub = np.full(self.alpha.shape[0], -np.inf), np.full(self.alpha.shape[0], np.inf)
        _escape_bounds(np.asarray(q, dtype=float), self.q_lower, self.q_upper, self.qdot_max, self.alpha, lb, ub)
        return lb, ub

    def narrow_box(self, state, dt, lb, ub):  # the kernel's own call, without a pack (the planner's every tick)
        _escape_bounds(state.q, self.q_lower, self.q_upper, self.qdot_max, self.alpha, lb, ub)
        return True


def escape_velocity_bounds(robot: RobotSpec, q, alpha: float):
    """Eq. (10) on its own: (lb, ub) at q."""
    return EscapeVelocityLimit(robot, alpha).bounds(q)


@njit(cache=True)
def _reachable_bounds(qdot, step, lb, ub):
    """[lb, ub] intersected with [qdot - step, qdot + step]; where they do not meet, the reachable value
    nearest [lb, ub] (the motor brakes, or speeds up, at its full rate)."""
    for j in range(qdot.shape[0]):
        lo, hi = qdot[j] - step[j], qdot[j] + step[j]
        if hi < lb[j]:
            lb[j] = ub[j] = hi
        elif lo > ub[j]:
            lb[j] = ub[j] = lo
        else:
            lb[j] = max(lb[j], lo)
            ub[j] = min(ub[j], hi)


@bounds_kernel("step", "engaged")
@njit(cache=True)
def _reach_kernel(pack, q, last, has_last, lb, ub):
    if has_last and pack[0].engaged:
        _reachable_bounds(last, pack.step, lb, ub)


class MotorLimit(CompiledBounds):
    """What the velocity motors can reach in one step: |qdot_cmd - qdot| <= a dt around the velocity they
    track, the last command (the shield's dynamic mode; ``acceleration`` a per joint, rad/s^2).
    ``set_velocity(qdot)`` (or the shield's ``set_last``) before each build; until then, or when not
    ``engaged`` (the shield's kinematic mode: one compiled kernel serves both modes), it adds nothing."""

    kernel = _reach_kernel

    def __init__(self, robot: RobotSpec, acceleration=None, engaged: bool = True):
        super().__init__(robot.n)
        if acceleration is None:  # the robot's (also what the deprecated robot.motor_acceleration reads as)
            acceleration = parameters_of(robot).dynamic.accelerations(robot.n)
        acceleration = np.broadcast_to(np.asarray(acceleration, dtype=float), (robot.n,)).copy()
        if not np.all(acceleration > 0):
            raise ValueError(f"acceleration must be positive (one value or one per joint), got {acceleration!r}")
        self.acceleration = acceleration
        self.engaged = bool(engaged)

    def set_velocity(self, qdot):
        self.set_last(qdot)

    @property
    def active(self) -> bool:
        return self.engaged and self.has_last

    @property
    def uses_last(self) -> bool:
        return self.engaged

    @property
    def qdot(self) -> np.ndarray:
        return self.last

    def pack(self, dt):
        return bounds_pack(_reach_kernel, self.acceleration.shape[0], step=self.acceleration * dt,
                           engaged=float(self.engaged))

    def narrow_box(self, state, dt, lb, ub):  # the kernel's own call, without a pack
        if self.active:
            _reachable_bounds(self.last, self.acceleration * dt, lb, ub)
        return True


# --- rows ------------------------------------------------------------------------------------------
@njit(cache=True)
def _tracking_rows(ee1, J1, ee2, J2, axes, x_d, xdot_d, k, rho, A, b, scale, error, start):
    """Eq. (3) for both arms: rows [J_1; 0] and [0; J_2] on the task axes, rhs xdot_d + k|e|^rho sgn(e),
    written from row ``start`` on."""
    m, n1 = axes.shape[0], J1.shape[1]
    A[start:start + 2 * m] = 0.0
    for arm in range(2):
        ee, J, offset = (ee1, J1, 0) if arm == 0 else (ee2, J2, n1)
        for i in range(m):
            row, ax = start + arm * m + i, axes[i]
            e = x_d[arm, i] - ee[ax]
            error[arm, i] = e
            rhs = xdot_d[arm, i] + k * abs(e) ** rho * np.sign(e)
            norm = 0.0
            for j in range(J.shape[1]):
                norm += J[ax, j] * J[ax, j]
            norm = max(np.sqrt(norm), 1e-12)
            for j in range(J.shape[1]):
                A[row, offset + j] = J[ax, j] / norm
            b[row] = rhs / norm
            scale[row] = norm


class TrackingTask(Contributor):
    """Eq. (3): J_i qdot_i = xdot_id + k |e_i|^rho sgn(e_i), e_i = x_id - x_i, relaxed by the penalised
    slack of problem.py. ``set_target(x_d, xdot_d)`` (shape (2, m)) before each build."""

    def __init__(self, robot: RobotSpec, k: float, rho: float):
        if not (np.isfinite(k) and k > 0):
            raise ValueError(f"k must be positive, got {k!r}")
        if not 0 < rho <= 1:
            raise ValueError(f"rho must be in (0, 1], got {rho!r}")
        self.k, self.rho, self.m = float(k), float(rho), robot.m
        self.axes = np.array(robot.task_axes, dtype=np.int64)
        self.eq_capacity = 2 * robot.m
        self.x_d, self.xdot_d = np.zeros((2, robot.m)), np.zeros((2, robot.m))
        self.error = np.zeros((2, robot.m))

    def set_target(self, x_d, xdot_d):
        for name, value in (("x_d", x_d), ("xdot_d", xdot_d)):
            value = np.asarray(value, dtype=float)
            if value.shape != (2, self.m):
                raise ValueError(f"{name} must have shape (2, {self.m}), got {value.shape}")
            getattr(self, name)[:] = value

    def apply(self, builder, state, dt):
        start = builder.add_eq_block("tracking", self.eq_capacity, views=False)
        arm1, arm2 = state.arms
        _tracking_rows(arm1.ee, arm1.ee_jacobian, arm2.ee, arm2.ee_jacobian, self.axes, self.x_d, self.xdot_d,
                       self.k, self.rho, builder.A, builder.b, builder.eq_scale, self.error, start)
        builder.info["error"] = self.error


class RowScratch(NamedTuple):
    """Rows a screen composes and then drops (the fast path's): G, h, their scales and ids."""

    G: np.ndarray
    h: np.ndarray
    scale: np.ndarray
    ids: np.ndarray


class FastPathScratch(NamedTuple):
    """``CollisionLimit``'s buffers for the fast path, as the compiled shield reads them: the screen's per
    joint speed bound and per point bounds, the candidate pairs, the pair distances, then ``RowScratch``'s
    fields (flat: one pack)."""

    vmax: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    candidates: np.ndarray
    distances: np.ndarray
    G: np.ndarray
    h: np.ndarray
    scale: np.ndarray
    ids: np.ndarray


class CollisionLimit(Contributor):
    """Eq. (7): d/dt d_kl >= -K (d_kl - D_kl) for every pair of key points of the two arms, where pair (k, l)
    keeps D_kl = ``clearance`` + rho_k + rho_l.

    Two distances, two names: ``safety_distance`` is the paper's D (r_1 + r_2 + delta_d); ``clearance`` is
    what every pair keeps beyond its two radii. For the paper's key points (``point_radii`` None: radii
    0) the clearance is D itself; over ``robot.enveloped`` (the shield's: the key points plus spheres
    covering every collision shape, each with its radius) it is delta_d = D - 2 r between sphere
    surfaces (plus the dynamic-mode margin the shield adds).
    ``metric="distance"`` (default) uses d_kl >= D_kl, i.e. D_dis = d_kl - D_kl, the derivation of eq. (5);
    ``"squared"`` takes eq. (4) literally, d_kl^2 >= D_kl^2. In a loop sampled at dt the constraint gives
    d_{k+1} - D ~ (1 - K dt)(d_k - D), safe only for K dt <= 1: K is capped at 1/dt here, and only here.
    The state must come from ``robot``'s kinematics.
    """

    def __init__(self, robot: RobotSpec, K: float, metric: str = "distance", screen: bool = True,
                 clearance: float | None = None, max_gain: float = np.inf):
        if not (np.isfinite(K) and K > 0):
            raise ValueError(f"K must be positive, got {K!r}")
        if metric not in COLLISION_METRICS:
            raise ValueError(f"collision_metric must be one of {COLLISION_METRICS}, got {metric!r}")
        self.K, self.squared, self.screen = float(K), metric == "squared", bool(screen)
        self.max_gain = float(max_gain)  # a further cap (the shield's dynamic mode: what the motors can follow)
        self.a, self.b = (len(points) for points in robot.key_points)
        self.safety_distance = robot.safety_distance
        if robot.point_radii is None:  # the paper's: every pair keeps D (bit for bit: D + 0 + 0)
            self.clearance, self.rho1, self.rho2 = robot.safety_distance, np.zeros(self.a), np.zeros(self.b)
        else:
            self.clearance = robot.safety_distance - 2 * robot.envelope_radius
            self.rho1, self.rho2 = (np.array(r, dtype=float) for r in robot.point_radii)
        if clearance is not None:  # kept beyond the radii instead (the shield's dynamic mode: plus its margin)
            self.clearance = float(clearance)
        self.ineq_capacity = self.a * self.b
        self.distances = np.zeros((self.a, self.b))
        self._vmax, self._s1, self._s2 = np.zeros(robot.n), np.zeros(self.a), np.zeros(self.b)
        self._candidates = np.zeros(self.a * self.b, dtype=np.int64)
        cap = self.a * self.b  # the fast path's rows (narrow_box)
        self._scratch = RowScratch(np.zeros((cap, robot.n)), np.zeros(cap), np.ones(cap), np.zeros(cap, dtype=np.int64))
        self.fast_path_buffers = FastPathScratch(self._vmax, self._s1, self._s2, self._candidates, self.distances,
                                                 *self._scratch)

    @property
    def D(self) -> float:
        """Deprecated: it meant ``clearance`` (the paper's D is ``safety_distance``)."""
        warnings.warn("CollisionLimit.D is deprecated: use clearance (what each pair keeps beyond its radii) or "
                      "safety_distance (the paper's D)", DeprecationWarning, stacklevel=2)
        return self.clearance

    @D.setter
    def D(self, value):
        warnings.warn("CollisionLimit.D is deprecated: use clearance", DeprecationWarning, stacklevel=2)
        self.clearance = value

    def pair_bounds(self, state, lb, ub) -> np.ndarray:
        """(a, b): the pre-screen's certified bound on sum_j |G_kl,j| max(|lb_j|, |ub_j|) for each pair
        (before any Jacobian is built). A pair is dropped when this is <= K D_dis."""
        vmax = np.maximum(np.abs(lb), np.abs(ub))
        n1 = state.arms[0].joint_origins.shape[0]
        s1, s2 = np.zeros(self.a), np.zeros(self.b)
        for arm, vm, out in ((state.arms[0], vmax[:n1], s1), (state.arms[1], vmax[n1:], s2)):
            _point_speed_bounds(arm.key_points, arm.joint_origins, arm.key_joint_counts, vm, out)
        bound = s1[:, None] + s2[None, :]
        return 2.0 * state.pair_distances() * bound if self.squared else bound

    def gain(self, dt: float) -> float:
        """The collision gain used at control step dt: min(K, 1/dt, max_gain)."""
        return min(self.K, 1.0 / dt, self.max_gain)

    def _candidates_in(self, state, lb, ub, K, screen) -> int:
        """Eq. (6) distances into ``distances`` and the pairs that pass the pre-screen (1) in [lb, ub]."""
        arm1, arm2 = state.arms
        return _collision_candidates(arm1.key_points, arm1.joint_origins, arm1.key_joint_counts, arm2.key_points,
                                     arm2.joint_origins, arm2.key_joint_counts, lb, ub, self.clearance, self.rho1,
                                     self.rho2, K, self.squared, screen, self.distances, self._vmax, self._s1,
                                     self._s2, self._candidates)

    def narrow_box(self, state, dt, lb, ub):
        """No row can bind in [lb, ub]: no pair passes the certified pre-screen (1), or every pair that does
        is dropped by the exact screen (2), as ``apply`` would drop it (unscreened: rows always). (1) bounds
        each point's speed by max(|lb|, |ub|), no tighter than the velocity limit when the box is the
        motors' narrow reach around a fast command (dynamic mode); (2) reads the box itself."""
        if not self.screen:
            return False
        K = self.gain(dt)
        candidates = self._candidates_in(state, lb, ub, K, True)
        if not candidates:
            return True
        arm1, arm2 = state.arms
        G, h, scale, ids = self._scratch
        return not _collision_rows(arm1.key_points, arm1.key_jacobians, arm2.key_points, arm2.key_jacobians,
                                   self._candidates, candidates, lb, ub, self.clearance, self.rho1, self.rho2, K,
                                   self.squared, True, G, h, scale, ids, 0, 0)

    def apply(self, builder, state, dt):
        arm1, arm2 = state.arms
        if arm1.key_points.shape[0] != self.a or arm2.key_points.shape[0] != self.b:
            raise ValueError(f"the state has {arm1.key_points.shape[0]} x {arm2.key_points.shape[0]} key points, "
                             f"this limit {self.a} x {self.b}: build the state with the same robot's kinematics")
        K = self.gain(dt)
        candidates = self._candidates_in(state, builder.lb, builder.ub, K, self.screen)
        count = 0
        if candidates:  # only now are the Jacobians built
            count = _collision_rows(arm1.key_points, arm1.key_jacobians, arm2.key_points, arm2.key_jacobians,
                                    self._candidates, candidates, builder.lb, builder.ub, self.clearance, self.rho1,
                                    self.rho2, K, self.squared, self.screen, builder.G, builder.h, builder.ineq_scale,
                                    builder.ineq_ids, builder.ineq_count, builder.id_offset)
        builder.commit_ineq("collision", count, self.ineq_capacity, ids_global=True)
        builder.info["distances"] = self.distances


class BodyCollisionLimit(Contributor):
    """Eq. (7)'s rows for the whole robot beyond arm against arm: each arm sphere against the fixed links and
    obstacles, and against the spheres of its own arm's links that the collision model checks
    (dualarm_env/body.py's ``CollisionWorld``: which pairs, their distances), d/dt d >= -K (d - clearance),
    with the same gain and the same two screens as ``CollisionLimit``. The spheres are the covering spheres
    of ``robot.enveloped`` (evaluated from the state's q with its own kinematics when the state is another
    chain's, e.g. the paper's key points of the planner)."""

    def __init__(self, world, K: float, screen: bool = True, clearance: float | None = None,
                 max_gain: float = np.inf):
        if not (np.isfinite(K) and K > 0):
            raise ValueError(f"K must be positive, got {K!r}")
        self.world, self.K, self.screen = world, float(K), bool(screen)
        self.kinematics = world.robot.enveloped.kinematics
        self.clearance = world.clearance if clearance is None else float(clearance)
        self.max_gain = float(max_gain)
        self.ineq_capacity = FACE_ROWS * len(world)  # rows (and row ids) per pair: world._world_rows
        #: per arm and joint, the longest distance from the joint to a sphere it moves (``joint_point_lengths``)
        self.reach = tuple(joint_point_lengths(arm).max(axis=0, initial=0.0) for arm in self.kinematics.arms)
        n = world.robot.n
        sizes = [len(arm._point_frames) for arm in self.kinematics.arms]
        self._vmax, self._s1, self._s2 = np.zeros(n), np.zeros(sizes[0]), np.zeros(sizes[1])
        cap = max(1, self.ineq_capacity)
        self._candidates = np.zeros(max(1, len(world)), dtype=np.int64)
        self._scratch = RowScratch(np.zeros((cap, n)), np.zeros(cap), np.ones(cap), np.zeros(cap, dtype=np.int64))

    def gain(self, dt: float) -> float:
        return min(self.K, 1.0 / dt, self.max_gain)

    def _rows(self, state, lb, ub, dt, screen, G, h, scale, ids, start, id_offset) -> int:
        state = self.kinematics.state(state.q)
        (arm1, arm2), arrays, K = state.arms, self.world.arrays(), self.gain(dt)
        count = _world_candidates(arm1.points, arm1.joint_origins, arm1.joint_counts, arm2.points, arm2.joint_origins,
                                  arm2.joint_counts, *arrays, *self.world.shared.at(state), *self.reach,
                                  self.clearance, K, lb, ub, screen, self._vmax, self._s1, self._s2, self._candidates)
        if not count:  # the Jacobians are built only now
            return 0
        return _world_rows(arm1.points, arm1.jacobians, arm2.points, arm2.jacobians, *arrays, self.clearance, K, lb, ub,
                           screen, self._candidates, count, G, h, scale, ids, start, id_offset)

    def narrow_box(self, state, dt, lb, ub):
        """No row can bind in [lb, ub] (both screens drop every pair)."""
        if not self.screen:
            return False
        if self.world.empty:
            return True
        G, h, scale, ids = self._scratch
        return self._rows(state, lb, ub, dt, True, G, h, scale, ids, 0, 0) == 0

    def apply(self, builder, state, dt):
        count = 0
        if not self.world.empty:
            count = self._rows(state, builder.lb, builder.ub, dt, self.screen, builder.G, builder.h,
                               builder.ineq_scale, builder.ineq_ids, builder.ineq_count, builder.id_offset)
        builder.commit_ineq("body", count, self.ineq_capacity, ids_global=True)
