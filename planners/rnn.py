"""The paper's recurrent neural network (eq. 14) as a QP solver, for any QPProblem.

    eps qddot     = -qdot + P_Omega(H^-1 (-c + A^T lambda1 - G^T lambda2))      (14a)
    eps lambda1'  = b - A qdot,  |lambda1| <= L                                    (14b)
    eps lambda2'  = -lambda2 + (lambda2 + G qdot - h)^+                            (14c)

For the paper's planner H = I, c = 0, A qdot = b is eq. (3) and G qdot <= h eq. (7); for the shield
c = -a. The bound on lambda1 is the exact penalty of the tracking slack (problem.py): a projection like
P_Omega (Lemma 1 holds for any box), it stops lambda1 winding up when tracking and safety conflict.
The state (qdot, lambda1, lambda2) is warm-started from the previous Solution; in ``mode="coupled"``
(the paper's) the network runs for exactly one control period dt of its own time per tick,
integrated alongside the robot; in ``mode="converged"`` it runs until its KKT residual falls below
``tol`` (or ``max_steps``), which makes it a solver of each tick's QP.

Integrator: explicit Euler of (14) is stable only for h/eps below ~2/sigma_max^2 of the stacked rows and
rings at h = 2 eps. We use a semi-implicit step with r = h / eps:
    qdot    <- (qdot + r P_Omega(H^-1 (-c + A^T l1 - G^T l2))) / (1 + r)   (leak term implicit)
    l1      <- clip(l1 + r (b - A qdot), -L, L)                          (with the new qdot)
    l2      <- max(l2 + r (G qdot - h), l2 / (1 + r))                    (exact on both branches of (.)^+)
Its linearisation is stable for r * sigma_max^2(A H^-1 A^T) < 2, and sigma_max^2 <= ||A||_F^2 / min H,
known exactly for unit-norm rows, so r = r_scale min H / ||A||_F^2 (r_scale = 1.5) is always safe.
``safety_priority`` c scales the inequality rows inside the network (same QP, same optimum): their duals
react c^2 times faster, which shrinks the dip below D while lambda2 builds up when a pair becomes
active (measured on a head-on conflict: 4.6 mm at c = 1, 0.2 mm at c = 3). ``margin`` aims that far
inside the rows (default: 2 tol in converged mode, 0 coupled), so that a residual of tol still meets
the true rows. The loop runs in numba and
allocates nothing per iteration; inactive duals are flushed to zero before they turn subnormal (which
slowed every step ~9x).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from planners.problem import QPProblem
from planners.solvers import Solution, Solver, _gather, _kkt_residual, _paper_duals, box_solution

MODES = ("coupled", "converged")


@njit(cache=True)
def _integrate(qdot, l1, l2, H, c, A, b, G, h, lb, ub, prio, margin, r, L, steps, tol, check_every, noise):
    """``steps`` semi-implicit steps of eq. (14) with rows G scaled by ``prio`` (duals l2 in that
    scale), or fewer once the KKT residual is below tol. Updates qdot, l1, l2 in place.

    Each sum runs over its terms in the same order as the plain loops would (``_kkt_residual``'s), only
    laid out so that every joint's or row's sum advances together (vectorisable, contiguous); a row whose
    dual is 0 adds nothing to the joints' sums and is skipped."""
    n, me, p = qdot.shape[0], A.shape[0], G.shape[0]
    Gp = np.empty((p, n))  # the scaled rows, row-major for the joints' sums
    Gp_t = np.empty((n, p))  # and joint-major for the rows' sums
    At = np.empty((n, me))
    for i in range(p):
        for j in range(n):
            Gp[i, j] = G[i, j] * prio
            Gp_t[j, i] = Gp[i, j]
    for i in range(me):
        for j in range(n):
            At[j, i] = A[i, j]
    offset = np.empty(p)
    for i in range(p):
        offset[i] = -((h[i] - margin) * prio)
    s, eq_residual, g = np.empty(n), np.empty(me), np.empty(p)
    done = 0
    for step in range(steps):
        for j in range(n):
            s[j] = -c[j]
        for i in range(me):
            for j in range(n):
                s[j] += A[i, j] * l1[i]
        for i in range(p):
            if l2[i] != 0.0:
                for j in range(n):
                    s[j] -= Gp[i, j] * l2[i]
        for j in range(n):
            target = min(max(s[j] / H[j], lb[j]), ub[j])
            qdot[j] = (qdot[j] + r * target) / (1.0 + r)
            if step == 0 and noise.shape[0] > 0:
                qdot[j] += noise[j]
        eq_residual[:] = b
        g[:] = offset
        for j in range(n):
            for i in range(me):
                eq_residual[i] -= At[j, i] * qdot[j]
            for i in range(p):
                g[i] += Gp_t[j, i] * qdot[j]
        for i in range(me):
            l1[i] = min(max(l1[i] + r * eq_residual[i], -L), L)
        for i in range(p):
            l2[i] = max(l2[i] + r * g[i], l2[i] / (1.0 + r))
            if l2[i] < 1e-200:  # inactive duals decay geometrically: flush them before subnormals
                l2[i] = 0.0
        done = step + 1
        checking = tol > 0.0 and (done % check_every == 0 or done == steps)
        if checking and _kkt_residual(H, c, A, b, G, h, lb, ub, L, qdot, l1, l2, prio, margin) < tol:
            break
    return done


@njit(cache=True)
def _tick(qdot, warm_eq, warm_by_id, ids, eq_scale, ineq_scale, size, H, c, A, b, G, h, lb, ub, prio, margin, L, dt,
          epsilon, r_scale, max_steps, tol, check_every, noise, clip_command):
    """One solve: gather the warm duals onto this problem's rows (zeros without a warm start), pick the
    step from the row count (module docstring), run ``_integrate`` from the clipped warm start. Returns
    (command, slack b - A qdot, lambda1, lambda2 (unit rows), the same in the rows' own scale, steps,
    KKT residual); qdot (the network state) is updated in place."""
    n, me, p = qdot.shape[0], A.shape[0], G.shape[0]
    if warm_eq.shape[0] == me and warm_by_id.shape[0] == size:
        l1, l2 = _gather(warm_eq, eq_scale, warm_by_id, ids, ineq_scale)
        for i in range(p):
            l2[i] /= prio  # network duals l2 = (unit-row duals) / c
    else:
        l1, l2 = np.zeros(me), np.zeros(p)
    command, slack = np.empty(n), np.empty(me)
    for j in range(n):
        qdot[j] = min(max(qdot[j], lb[j]), ub[j])
    r_max = r_scale * H.min() / (me + prio**2 * p)  # min H / ||[A; cG]||_F^2
    if dt > 0.0:  # coupled: one control period of network time
        steps = max(1, int(np.ceil(dt / epsilon / r_max)))
        r, tol = dt / epsilon / steps, 0.0
    else:
        steps, r = max_steps, r_max
    done = _integrate(qdot, l1, l2, H, c, A, b, G, h, lb, ub, prio, margin, r, L, steps, tol, check_every, noise)
    for i in range(p):
        l2[i] *= prio
    for j in range(n):
        command[j] = min(max(qdot[j], lb[j]), ub[j]) if clip_command else qdot[j]
    for i in range(me):
        s = b[i]
        for j in range(n):
            s -= A[i, j] * qdot[j]
        slack[i] = s
    residual = _kkt_residual(H, c, A, b, G, h, lb, ub, L, qdot, l1, l2, 1.0, 0.0)
    eq_paper, by_id = _paper_duals(l1, eq_scale, l2, ineq_scale, ids, size)
    return command, slack, l1, l2, eq_paper, by_id, done, residual


class RNNSolver(Solver):
    """Eq. (14) as a solver (module docstring). ``epsilon`` is the network's time constant (s)."""

    name = "rnn"

    def __init__(self, epsilon: float = 1e-3, mode: str = "coupled", r_scale: float = 1.5, tol: float = 1e-6,
                 max_steps: int = 20000, velocity_noise: float = 0.0, seed: int = 0, safety_priority: float = 3.0,
                 margin: float | None = None, check_every: int = 50):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if margin is None:  # converged: aim 2 tol inside, so that a residual of tol still meets the rows
            margin = 2 * tol if mode == "converged" else 0.0
        checks = (("epsilon", epsilon, epsilon > 0), ("r_scale", r_scale, 0 < r_scale < 2),
                  ("tol", tol, tol >= 0), ("velocity_noise", velocity_noise, velocity_noise >= 0),
                  ("safety_priority", safety_priority, safety_priority >= 1), ("margin", margin, margin >= 0))
        for name, value, ok in checks:
            if not (np.isfinite(value) and ok):
                allowed = "in (0, 2) for a stable step" if name == "r_scale" else ">= 1" if name == "safety_priority" \
                    else "> 0" if name == "epsilon" else ">= 0"
                raise ValueError(f"{name} must be {allowed}, got {value!r}")
        for name, value in (("max_steps", max_steps), ("check_every", check_every)):
            if not (isinstance(value, (int, np.integer)) and value >= 1):
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        self.epsilon, self.mode, self.r_scale, self.tol = float(epsilon), mode, float(r_scale), float(tol)
        self.max_steps, self.check_every = int(max_steps), int(check_every)
        self.safety_priority, self.margin = float(safety_priority), float(margin)
        self.velocity_noise, self.seed = float(velocity_noise), seed
        self.reset()

    def reset(self):
        self._rng = np.random.default_rng(self.seed)

    def solve(self, problem: QPProblem, warm_start: Solution | None = None) -> Solution:
        box = box_solution(problem) if self.velocity_noise == 0 else None
        if box is not None:
            return box
        if warm_start is None:
            qdot, warm_eq, warm_by_id = np.zeros(problem.n), _EMPTY, _EMPTY
        else:
            qdot = warm_start.state.get("qdot", warm_start.qdot).copy()
            warm_eq, warm_by_id = warm_start.eq_dual_paper, warm_start.ineq_dual_by_id
        noise = _EMPTY
        if self.velocity_noise > 0:
            # white noise of variance sigma^2 per control tick on the fed-back joint velocity (Section III-A-4)
            noise = self._rng.normal(0.0, self.velocity_noise, problem.n)
        command, slack, l1, l2, eq_paper, by_id, done, residual = _tick(
            qdot, warm_eq, warm_by_id, problem.ineq_ids, problem.eq_scale, problem.ineq_scale, problem.ineq_size,
            problem.H, problem.c, problem.A, problem.b, problem.G, problem.h, problem.lb, problem.ub,
            self.safety_priority, self.margin, problem.tracking_penalty, problem.dt if self.mode == "coupled" else 0.0,
            self.epsilon, self.r_scale, self.max_steps, self.tol, self.check_every, noise, self.velocity_noise == 0)
        feasible = residual < max(self.tol, 1e-3) if self.mode == "converged" else True
        return Solution.with_paper_duals(command, l1, l2, slack, residual, feasible, done, eq_paper, by_id,
                                         {"qdot": qdot})


_EMPTY = np.zeros(0)
