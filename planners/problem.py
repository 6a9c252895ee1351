"""The paper's velocity-level QP (eq. 11), built once from a kinematic state and shared by every solver.

    min  1/2 ||qdot||^2 + L ||s||_1                         (11a), plus a penalised tracking slack s
    s.t. J qdot + s = xdot_d + k |e|^rho sgn(e)             (11b, eq. 3), e = x_d - x
         max(qdot^-, alpha (q^- - q)) <= qdot <= min(qdot^+, alpha (q^+ - q))    (11c, eq. 10)
         J_ob qdot <= K D_dis                                (11d, eq. 7)

Two readings of the paper are documented choices:
- eq. (4) writes the squared norm, but its derivation (5) differentiates the distance itself: the
  default ``collision_metric="distance"`` uses d_kl >= D, i.e. D_dis = d_kl - D; ``"squared"`` takes
  the text literally with d_kl^2 >= D^2 (row 2 (A1 - A2)^T [J_1k, -J_2l], right-hand side K (d^2 - D^2)).
- Section III uses rho = 1, Section II asks 0 < rho < 1: rho is a parameter (default 1, as in Section III).

The slack makes the QP feasible whenever the limits and the collision rows are (safety wins over
tracking). Its penalty is exact (L1): while tracking is feasible and L exceeds the tracking duals
(measured |lambda1| <= ~6 in unit-row scale along the paper's scenarios; L = ``tracking_penalty`` = 10),
the optimum is that of the hard QP, s = 0; otherwise tracking gives way. For the RNN it is a box
|lambda1| <= L, a projection of the same kind as P_Omega: lambda1 cannot wind up, so lambda2 can win
quickly when safety and tracking conflict (with a quadratic penalty w/2 |s|^2 the dual would have to grow to w |s|).
Every row is scaled to unit norm: the feasible set and the optimum are unchanged, but the RNN's step
can then be chosen from the row count (see rnn.py), and the slack penalises task-space residuals in
m/s per row. Collision rows that no velocity inside the box can violate are screened out (exactly:
sum_j |G_ij| max(|lb_j|, |ub_j|) <= h_i), which keeps the problem small far from contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dualarm_env.kinematics import DualArmState
from dualarm_env.robots import PlannerParameters, RobotSpec

COLLISION_METRICS = ("distance", "squared")


@dataclass
class QPProblem:
    """One tick's QP with unit-norm rows. ``eq_scale``/``ineq_scale`` map the rows back to the paper's."""

    J: np.ndarray  # (2m, n) tracking rows (11b)
    b: np.ndarray  # (2m,)
    lb: np.ndarray  # (n,) escape-velocity bounds (eq. 10)
    ub: np.ndarray
    G: np.ndarray  # (p, n) screened collision rows J_ob (eq. 7)
    h: np.ndarray  # (p,) K D_dis
    pairs: np.ndarray  # (p, 2) key-point indices (k, l) of the kept rows
    pair_index: np.ndarray  # (p,) the same pairs as flat indices into the (a * b,) pair list
    eq_scale: np.ndarray  # (2m,) norms of the paper's tracking rows
    ineq_scale: np.ndarray  # (p,) norms of the paper's collision rows
    distances: np.ndarray  # (a, b) all key-point distances
    error: np.ndarray  # (2, m) tracking errors e_i
    tracking_penalty: float

    @property
    def n(self) -> int:
        return self.J.shape[1]

    def residuals(self, qdot: np.ndarray):
        """Tracking residual (m/s, paper scale) and worst collision-row violation (m/s, unit rows)."""
        tracking = (self.b - self.J @ qdot) * self.eq_scale
        violation = float(np.max(self.G @ qdot - self.h, initial=0.0))
        return tracking, violation


@dataclass(frozen=True)
class ProblemSettings:
    """The paper's parameters plus our documented choices."""

    params: PlannerParameters
    collision_metric: str = "distance"
    tracking_penalty: float = 10.0
    screen: bool = True

    def __post_init__(self):
        if self.collision_metric not in COLLISION_METRICS:
            raise ValueError(f"collision_metric must be one of {COLLISION_METRICS}, got {self.collision_metric!r}")
        p = self.params
        for name in ("k", "K", "alpha", "epsilon"):
            if not getattr(p, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(p, name)!r}")
        if not 0 < p.rho <= 1:
            raise ValueError(f"rho must be in (0, 1], got {p.rho!r}")
        if not self.tracking_penalty > 0:
            raise ValueError(f"tracking_penalty must be positive, got {self.tracking_penalty!r}")


def escape_velocity_bounds(robot: RobotSpec, q: np.ndarray, alpha: float):
    """Eq. (10): qdot_r^- = max(qdot^-, alpha (q^- - q)), qdot_r^+ = min(qdot^+, alpha (q^+ - q)).

    Outside a limit the bound points back inside at up to the velocity limit, so lb <= ub always.
    """
    q_lower, q_upper, qdot_max = robot.limits
    lb = np.clip(alpha * (q_lower - q), -qdot_max, qdot_max)
    ub = np.clip(alpha * (q_upper - q), -qdot_max, qdot_max)
    return np.minimum(lb, ub), np.maximum(lb, ub)


def collision_rows(robot: RobotSpec, state: DualArmState, K: float, metric: str = "distance"):
    """All key-point pairs (eq. 6-7): rows of J_ob, right-hand sides K D_dis, and the pair distances."""
    D = robot.safety_distance
    diff = state.pair_vectors()  # (a, b, 3): A_1(k) - A_2(l)
    dist = np.linalg.norm(diff, axis=-1)
    J1, J2 = state.arms[0].key_jacobians, state.arms[1].key_jacobians  # (a, 3, n1), (b, 3, n2)
    if metric == "distance":
        u = diff / np.maximum(dist, 1e-12)[..., None]
        rhs = K * (dist - D)
    else:
        u = 2.0 * diff
        rhs = K * (dist**2 - D**2)
    # row (k, l) = [-u^T J_1k, u^T J_2l]: minus the rate at which the pair separates
    left = -np.einsum("abi,aij->abj", u, J1)
    right = np.einsum("abi,bij->abj", u, J2)
    rows = np.concatenate([left, right], axis=-1)
    a, b = dist.shape
    return rows.reshape(a * b, -1), rhs.reshape(a * b), dist


@dataclass
class SafetyRows:
    """The safety part of eq. (11): escape-velocity bounds (11c) and screened unit collision rows (11d)."""

    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    h: np.ndarray
    pairs: np.ndarray
    pair_index: np.ndarray  # flat indices k * b + l of the kept pairs
    scale: np.ndarray
    distances: np.ndarray


def safety_rows(robot: RobotSpec, state: DualArmState, settings: ProblemSettings, K: float | None = None) -> SafetyRows:
    """Bounds (eq. 10) and collision rows (eq. 7) at one state; ``K`` overrides the paper's gain."""
    p = settings.params
    lb, ub = escape_velocity_bounds(robot, state.q, p.alpha)
    G, h, dist = collision_rows(robot, state, p.K if K is None else K, settings.collision_metric)
    index = np.arange(G.shape[0])
    if settings.screen:
        reach = np.abs(G) @ np.maximum(np.abs(lb), np.abs(ub))
        index = index[reach > h]
    G, h = G[index], h[index]
    scale = np.maximum(np.linalg.norm(G, axis=1), 1e-12)
    pairs = np.stack([index // dist.shape[1], index % dist.shape[1]], axis=1)
    return SafetyRows(lb, ub, G / scale[:, None], h / scale, pairs, index, scale, dist)


def build_problem(robot: RobotSpec, state: DualArmState, x_d, xdot_d, settings: ProblemSettings) -> QPProblem:
    """Eq. (11) at one kinematic state for references x_d, xdot_d of shape (2, m)."""
    p = settings.params
    axes = list(robot.task_axes)
    x = state.ee[:, axes]
    error = np.asarray(x_d) - x
    rhs = np.asarray(xdot_d) + p.k * np.abs(error) ** p.rho * np.sign(error)
    n1 = robot.kinematics.dofs[0]
    J = np.zeros((2 * robot.m, robot.n))
    J[: robot.m, :n1] = state.arms[0].ee_jacobian[axes]
    J[robot.m :, n1:] = state.arms[1].ee_jacobian[axes]
    b = rhs.ravel()
    safety = safety_rows(robot, state, settings)
    eq_scale = np.maximum(np.linalg.norm(J, axis=1), 1e-12)
    return QPProblem(
        J=J / eq_scale[:, None],
        b=b / eq_scale,
        lb=safety.lb,
        ub=safety.ub,
        G=safety.G,
        h=safety.h,
        pairs=safety.pairs,
        pair_index=safety.pair_index,
        eq_scale=eq_scale,
        ineq_scale=safety.scale,
        distances=safety.distances,
        error=error,
        tracking_penalty=settings.tracking_penalty,
    )
