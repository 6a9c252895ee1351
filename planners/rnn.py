"""The paper's recurrent neural network (eq. 14) solving the QP (eq. 11) online.

    eps qddot     = -qdot + P_Omega(J^T lambda1 - J_ob^T lambda2)           (14a)
    eps lambda1'  = xdot_d + k|e|^rho sgn(e) - J qdot,  |lambda1| <= L      (14b)
    eps lambda2'  = -lambda2 + (lambda2 + J_ob qdot - K D_dis)^+             (14c)

The bound on lambda1 is the exact penalty of the tracking slack (problem.py): a projection like P_Omega
(Lemma 1 holds for any box), it stops lambda1 winding up when tracking and safety conflict. The state (qdot, lambda1, lambda2) persists across control ticks (warm
start); in ``mode="coupled"`` (the paper's) the network runs for exactly one control period of its own
time per tick, integrated alongside the robot; in ``mode="converged"`` it runs until its KKT residual
falls below ``tol`` (or ``max_steps``), which makes it a solver of each tick's QP.

Integrator (measured, see README): explicit Euler of (14) is stable only for h/eps below
~2/sigma_max^2 of the stacked rows and rings at h = 2 eps. We use the semi-implicit step of
notes/rnn-dynamics.md, with r = h / eps:
    qdot    <- (qdot + r P_Omega(J^T l1 - G^T l2)) / (1 + r)        (leak term implicit)
    l1      <- clip(l1 + r (b - J qdot), -L, L)                     (with the new qdot)
    l2      <- max(l2 + r (G qdot - h), l2 / (1 + r))               (exact on both branches of (.)^+)
Its linearisation is stable for r * sigma_max^2 < 2 and sigma_max^2 <= ||A||_F^2, known exactly for our
unit-norm rows, so r = r_scale / ||A||_F^2 (r_scale = 1.5) is always safe; the substeps per tick follow.
``safety_priority`` c scales the collision rows inside the network (same QP, same optimum): their duals
react c^2 times faster, which shrinks the dip below D while lambda2 builds up when a pair becomes
active (measured on a head-on conflict: 4.6 mm at c = 1, 0.2 mm at c = 3). The loop runs in numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planners.base import Planner, PlanResult, kkt_residual
from planners.problem import QPProblem

MODES = ("coupled", "converged")


@njit(cache=True)
def _integrate(qdot, l1, l2, c, J, b, G, h, lb, ub, r, L, steps, tol, check_every, noise):
    """Run ``steps`` semi-implicit steps of eq. (14) for min 1/2|qdot|^2 - c^T qdot (c = 0 for the
    planner, c = a for the shield's projection of an action a), or stop once the residual is below tol."""
    done = 0
    residual = np.inf
    for step in range(steps):
        v = c + J.T @ l1 - G.T @ l2
        target = np.minimum(np.maximum(v, lb), ub)
        qdot = (qdot + r * target) / (1.0 + r)
        if noise.shape[0] > 0:
            qdot = qdot + noise[step]
        l1 = np.minimum(np.maximum(l1 + r * (b - J @ qdot), -L), L)
        g = G @ qdot - h
        l2 = np.maximum(l2 + r * g, l2 / (1.0 + r))
        for i in range(l2.shape[0]):  # inactive duals decay geometrically: flush them before subnormals
            if l2[i] < 1e-200:
                l2[i] = 0.0
        done = step + 1
        if J.shape[0] == 0 and G.shape[0] == 0:  # a pure box: one step from qdot = clip(c) is exact
            qdot = target
            residual = 0.0
            break
        if tol > 0.0 and (done % check_every == 0 or done == steps):
            v = c + J.T @ l1 - G.T @ l2
            r1 = np.max(np.abs(qdot - np.minimum(np.maximum(v, lb), ub)))
            residual = r1
            if J.shape[0] > 0:
                residual = max(residual, np.max(np.abs(l1 - np.minimum(np.maximum(l1 + b - J @ qdot, -L), L))))
            if G.shape[0] > 0:
                g = G @ qdot - h
                residual = max(residual, np.max(np.abs(l2 - np.maximum(l2 + g, 0.0))))
            if residual < tol:
                break
    return qdot, l1, l2, done


class RNNPlanner(Planner):
    """Eq. (14) as a planner. ``plan`` advances the network by one control period (coupled mode)."""

    name = "rnn"

    def __init__(self, robot, settings=None, mode: str = "coupled", r_scale: float = 1.5, tol: float = 1e-6,
                 max_steps: int = 20000, velocity_noise: float = 0.0, seed: int = 0, safety_priority: float = 3.0):
        super().__init__(robot, settings)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not 0 < r_scale < 2:
            raise ValueError(f"r_scale must be in (0, 2) for a stable step, got {r_scale!r}")
        if not velocity_noise >= 0:
            raise ValueError(f"velocity_noise must be >= 0, got {velocity_noise!r}")
        if not safety_priority >= 1:
            raise ValueError(f"safety_priority must be >= 1, got {safety_priority!r}")
        self.mode, self.r_scale, self.tol, self.max_steps = mode, r_scale, tol, max_steps
        self.safety_priority = safety_priority
        self.velocity_noise = velocity_noise
        self._rng = np.random.default_rng(seed)
        self.reset()

    def reset(self):
        n = self.robot.n
        self.qdot = np.zeros(n)
        self.lambda1 = np.zeros(2 * self.robot.m)  # paper scale
        self.lambda2 = np.zeros(len(self.robot.key_points[0]) * len(self.robot.key_points[1]))

    def solve(self, problem: QPProblem, dt: float) -> PlanResult:
        eps = self.settings.params.epsilon
        c = self.safety_priority
        G, h = problem.G * c, problem.h * c  # network duals l2 = (unit-row duals) / c
        r_max = self.r_scale / (problem.J.shape[0] + c**2 * problem.G.shape[0])  # ||[J; cG]||_F^2
        # warm start in the network's row scale; screened-out pairs had lambda2 = 0 at their optimum anyway
        l1 = self.lambda1 * problem.eq_scale
        l2 = self.lambda2[problem.pair_index] * problem.ineq_scale / c
        qdot0 = np.clip(self.qdot, problem.lb, problem.ub)
        if self.mode == "coupled":
            steps = max(1, int(np.ceil(dt / eps / r_max)))
            r, tol = dt / eps / steps, 0.0
        else:
            steps, r, tol = self.max_steps, r_max, self.tol
        noise = np.zeros((0, problem.n))
        if self.velocity_noise > 0:
            # white noise of variance sigma^2 per control tick on the fed-back joint velocity (Section III-A-4),
            # applied once per tick at its first substep
            noise = np.zeros((steps, problem.n))
            noise[0] = self._rng.normal(0.0, self.velocity_noise, problem.n)
        qdot, l1, l2, done = _integrate(qdot0, l1, l2, np.zeros(problem.n), problem.J, problem.b, G, h, problem.lb,
                                        problem.ub, r, problem.tracking_penalty, steps, tol, 50, noise)
        self.qdot = qdot
        self.lambda1 = l1 / problem.eq_scale
        self.lambda2 = self._pair_duals(problem, l2 * c)  # back to unit-row, then paper scale
        residual = kkt_residual(problem, qdot, l1, l2 * c)
        command = np.clip(qdot, problem.lb, problem.ub) if self.velocity_noise == 0 else qdot
        return PlanResult(
            qdot=command,
            lambda1=self.lambda1.copy(),
            lambda2=self.lambda2.copy(),
            slack=(problem.b - problem.J @ qdot) * problem.eq_scale,
            residual=residual,
            feasible=residual < max(self.tol, 1e-3) if self.mode == "converged" else True,
            iterations=done,
        )
