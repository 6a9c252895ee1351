"""The shield compiled for N sub-envs: ``Shield.batched(num_envs, state)`` (the batched vector env's filter).

Each sub-env's substep runs ``Shield.project`` with the same compiled kernels: eq. (10)'s bounds
(``_escape_bounds``; in dynamic mode narrowed to the motors' one-step reach around the sub-env's last
command, ``_reachable_bounds``, with the mode's gains and margins), the certified pre-screen of eq. (7)'s pairs
(``_collision_candidates``'s, as ``_screen_by_reach`` decides it) and, when no pair can bind, the clip (the fast path); else the Jacobians, the
rows (``_collision_rows``), the RNN's warm-started solve (``_tick``, eq. 14) and the check of every row to
``FEASIBILITY_TOL``. What numba cannot do, an exact solve (an exact backend's every binding call, or the
RNN's rare miss, the fallback), is handed back to Python (``EVENT_SOLVE``) and solved by the shield's own
solvers. Each sub-env keeps its own warm start and its own per-step decision log.

Only the shield of the built-in recipe (``recipes.shield_builder`` without ``extra`` contributors), with
the RNN in converged mode or an exact backend and no deadline, is compiled (either mode); for any other
``batched`` returns None and the vector env steps DualArmEnvs instead.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from dualarm_env.batch import (
    EVENT_NONE,
    EVENT_SOLVE,
    PHASE_FILTER,
    PHASE_STEP,
    env_phases,
    forward,
    world_distances,
)
from dualarm_env.filters import MODES
from dualarm_env.kinematics import _point_jacobians
from dualarm_env.world import _world_candidates, _world_rows
from planners.contributors import (
    _collision_candidates,
    _collision_rows,
    _escape_bounds,
    _reachable_bounds,
    _screen_by_reach,
    joint_point_lengths,
)
from planners.problem import QPProblem, _violation
from planners.recipes import is_shield_recipe
from planners.rnn import RNNSolver, _tick
from planners.solvers import FEASIBILITY_TOL, SAFE_WITHIN

SOLVE_EXACT, SOLVE_FALLBACK = 1, 2  # why a sub-env waits for Python: an exact backend, or the RNN missed a row


@njit(cache=True)
def _log(i, qdot, a, qdot_max, feasible, fallback, logs):
    """``_ShieldLog.add`` for sub-env i (dualarm_env/env.py): the correction is ``Shield.project``'s."""
    total, count, correction, active, all_feasible, fallbacks = logs
    c = 0.0
    for j in range(qdot.shape[0]):
        total[i, j] += qdot[j]
        d = (qdot[j] - a[j]) / qdot_max[j]
        c += d * d
    c = np.sqrt(c)
    count[i] += 1
    correction[i] = max(correction[i], c)
    active[i] |= c > 1e-6
    all_feasible[i] &= feasible
    fallbacks[i] += fallback


@njit(cache=True)
def _filter(i, state, chain, consts, buffers, logs):
    """Sub-env i's ``Shield.project`` at its q for its nominal command; its output goes to ``cmd[i]``.
    Returns ``EVENT_SOLVE`` when an exact solve must run in Python (the problem waits in the buffers)."""
    q, command, cmd = state[0][i], state[2][i], state[3]
    (f1, f2, lower, upper, qdot_max, alpha, clearance, rho1, rho2, K, squared, screen, weight, exact,
     prio, margin, L, epsilon, r_scale, max_steps, tol, check_every, lengths1, lengths2, dynamic, reach,
     safe_within) = consts[:27]
    world, (body_clearance, body_K, body_offset, reach1, reach2) = consts[27:30], consts[30:35]  # flat: no nesting
    (lbs, ubs, Gs, hs, scales, idss, rows, dists, vmaxs, s1s, s2s, cands, warm_qdot, warm_by_id, has_warm, kind,
     last, has_last, world_cands, world_s1, world_s2) = buffers
    n = q.shape[0]
    lb, ub = lbs[i], ubs[i]
    for j in range(n):
        lb[j], ub[j] = -np.inf, np.inf
    _escape_bounds(q, lower, upper, qdot_max, alpha, lb, ub)
    if dynamic:  # MotorLimit: the reach is centred on the last command (the measured velocity after a reset)
        if not has_last[i]:
            last[i] = state[1][i]
            has_last[i] = True
        _reachable_bounds(last[i], reach, lb, ub)
    if not state[20][i]:  # the envelope's forward pass at q (shared with the env's monitor)
        forward(i, state, chain)
    p1, p2, o1, z1, o2, z2 = state[14][i], state[15][i], state[16][i], state[17][i], state[18][i], state[19][i]
    k1, k2 = p1[1:], p2[1:]  # row 0: the end effectors
    if screen and not squared:  # the same candidates, most pairs without a square root
        count = _screen_by_reach(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, vmaxs[i], s1s[i],
                                 s2s[i], cands[i], lengths1, lengths2)
    else:
        count = _collision_candidates(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, squared,
                                      screen, dists[i], vmaxs[i], s1s[i], s2s[i], cands[i])
    body = 0  # the whole-body rows' candidates (BodyCollisionLimit), by the same pre-screen
    if world[0].shape[0] > 0:  # at the distances the env's monitor evaluated at this q (the same world)
        body = _world_candidates(p1, o1, f1, p2, o2, f2, *world, *world_distances(i, state, world), reach1, reach2,
                                 body_clearance, body_K, lb, ub, screen, vmaxs[i], world_s1[i], world_s2[i],
                                 world_cands[i])
    p = 0
    if not screen or count > 0 or body > 0:  # some row may bind: compose the rows (their Jacobians only now)
        J1, J2 = _point_jacobians(p1, o1, z1, f1), _point_jacobians(p2, o2, z2, f2)
        if not screen or count > 0:
            p = _collision_rows(k1, J1[1:], k2, J2[1:], cands[i], count, lb, ub, clearance, rho1, rho2, K, squared,
                                screen, Gs[i], hs[i], scales[i], idss[i], 0, 0)
        if body > 0:
            p += _world_rows(p1, J1, p2, J2, *world, body_clearance, body_K, lb, ub, screen, world_cands[i], body,
                             Gs[i], hs[i], scales[i], idss[i], p, body_offset)
    rows[i] = p
    out = cmd[i]
    if p == 0:  # no row: the projection onto the box is a clip
        for j in range(n):
            out[j] = min(max(command[j], lb[j]), ub[j])
        last[i] = out
        _log(i, out, command, qdot_max, True, 0, logs)
        return EVENT_NONE
    if exact:
        kind[i] = SOLVE_EXACT
        return EVENT_SOLVE
    H, c = np.empty(n), np.empty(n)
    for j in range(n):
        H[j] = weight
        c[j] = 0.0 - weight * command[j]
    G, h, scale, ids = Gs[i, :p], hs[i, :p], scales[i, :p], idss[i, :p]
    size = warm_by_id.shape[1]
    empty = np.zeros(0)
    network = warm_qdot[i].copy() if has_warm[i] else np.zeros(n)
    warm = warm_by_id[i].copy() if has_warm[i] else empty
    qdot, _, _, _, _, by_id, _, _ = _tick(network, empty, warm, ids, empty, scale, size, H, c, np.zeros((0, n)),
                                          empty, G, h, lb, ub, prio, margin, L, 0.0, epsilon, r_scale, max_steps, tol,
                                          check_every, empty, True)
    warm_qdot[i] = network
    warm_by_id[i] = by_id
    has_warm[i] = True
    violation = _violation(qdot, lb, ub, G, h)
    if violation > FEASIBILITY_TOL:
        kind[i] = SOLVE_FALLBACK
        return EVENT_SOLVE
    out[:] = qdot
    last[i] = out
    _log(i, out, command, qdot_max, violation <= safe_within, 0, logs)
    return EVENT_NONE


@njit(cache=True)
def _run(i, state, robot, chain, consts, buffers, logs):
    """Sub-env i's remaining substeps, each filtered before it is integrated (or until an event)."""
    running, phase, event = state[5], state[7], state[8]
    while running[i]:
        if phase[i] == PHASE_FILTER:
            e = _filter(i, state, chain, consts, buffers, logs)
            if e != EVENT_NONE:
                event[i] = e
                return
            phase[i] = PHASE_STEP
        e = env_phases(i, state, robot, chain, PHASE_FILTER)
        if e != EVENT_NONE:
            event[i] = e
            return


@njit(parallel=True, cache=True)
def _advance(state, robot, chain, consts, buffers, logs):
    """Every running sub-env's remaining substeps, in parallel over sub-envs."""
    for i in prange(state[0].shape[0]):
        _run(i, state, robot, chain, consts, buffers, logs)


def compilable(shield, kinematics=None, world=None) -> bool:
    """Whether ``shield`` is one ``BatchShield`` can run: the built-in recipe, a known mode, the RNN in
    converged mode without noise or an exact backend, no deadline, (when given) ``kinematics``, the
    chain the env evaluates, the one the shield evaluates, and whole-body rows only of the env's ``world``
    (whose distances the env's monitor evaluates for both)."""
    if kinematics is not None and not _same_chain(kinematics, shield.kinematics):
        return False
    if shield.body is not None and shield.body.world is not world:
        return False
    recipe = is_shield_recipe(shield.builder, body=True)
    solver = shield.solver
    rnn = type(solver) is RNNSolver and solver.mode == "converged" and solver.velocity_noise == 0
    return (recipe and shield.mode in MODES and shield.deadline is None and shield.dt is not None
            and (rnn or bool(solver.exact)))


def _same_chain(a, b) -> bool:
    return a is b or (len(a._chain_args) == len(b._chain_args)
                      and all(np.array_equal(x, y) for x, y in zip(a._chain_args, b._chain_args)))


class BatchShield:
    """N sub-envs' shields in one compiled loop (module docstring); made by ``Shield.batched``."""

    def __init__(self, shield, num_envs: int):
        self.shield = shield
        n, collision, limit = shield.robot.n, shield.collision, shield.limit
        kinematics = shield.kinematics
        solver = shield.solver
        exact = bool(solver.exact)
        rnn = (1.0, 0.0, 1e-3, 1.5, 1, 0.0, 1) if exact else (
            solver.safety_priority, solver.margin, solver.epsilon, solver.r_scale, solver.max_steps, solver.tol,
            solver.check_every)
        self.tracking_penalty = shield.settings.tracking_penalty
        self.weight = float(shield.objective.weight)
        self.dynamic = shield.mode == "dynamic"
        self.safe_within = float(shield.dynamic.safe_within) if self.dynamic else SAFE_WITHIN
        self.consts = (kinematics.arms[0]._point_frames, kinematics.arms[1]._point_frames,
                       limit.q_lower, limit.q_upper, limit.qdot_max, limit.alpha, float(collision.clearance),
                       collision.rho1, collision.rho2, float(collision.gain(shield.dt)), collision.squared,
                       collision.screen, self.weight, exact, float(rnn[0]), float(rnn[1]), float(self.tracking_penalty),
                       float(rnn[2]), float(rnn[3]), int(rnn[4]), float(rnn[5]), int(rnn[6]),
                       joint_point_lengths(kinematics.arms[0]), joint_point_lengths(kinematics.arms[1]),
                       self.dynamic, shield.motor.acceleration * shield.dt, self.safe_within, *self._world(shield))
        a, b = collision.a, collision.b
        world_cap = 0 if shield.body is None else shield.body.ineq_capacity
        cap = collision.ineq_capacity + world_cap
        P1, P2 = (len(arm._point_frames) for arm in kinematics.arms)
        N = num_envs
        self.buffers = (np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, cap, n)), np.zeros((N, cap)),
                        np.ones((N, cap)), np.zeros((N, cap), dtype=np.int64), np.zeros(N, dtype=np.int64),
                        np.zeros((N, a, b)), np.zeros((N, n)), np.zeros((N, a)), np.zeros((N, b)),
                        np.zeros((N, cap), dtype=np.int64), np.zeros((N, n)), np.zeros((N, cap)),
                        np.zeros(N, dtype=np.bool_), np.zeros(N, dtype=np.int64), np.zeros((N, n)),
                        np.zeros(N, dtype=np.bool_), np.zeros((N, max(1, 0 if shield.body is None else len(shield.body.world))), dtype=np.int64),
                        np.zeros((N, P1)), np.zeros((N, P2)))
        self.logs = (np.zeros((N, n)), np.zeros(N, dtype=np.int64), np.zeros(N), np.zeros(N, dtype=np.bool_),
                     np.ones(N, dtype=np.bool_), np.zeros(N, dtype=np.int64))
        self._actions = np.zeros((N, n))
        self.fallbacks = 0  # the RNN's exact fallbacks, over all sub-envs and calls
        self.exact_solves = 0  # exact solves run in Python (an exact backend's binding calls, and the fallbacks)

    @staticmethod
    def _world(shield):
        """The whole-body rows' constants: the world's arrays (body.CollisionWorld; none: no pair), their
        clearance and gain in the shield's mode, their first row id (after eq. 7's arm pairs) and each arm's
        reach per joint (``BodyCollisionLimit.reach``)."""
        body, offset = shield.body, shield.collision.ineq_capacity
        if body is None:
            from dualarm_env.body import CollisionWorld

            none = np.zeros(shield.robot.n)
            return *CollisionWorld(shield._spec, whole_body=False).arrays(), 0.0, 1.0, offset, none, none
        return *body.world.arrays(), float(body.clearance), float(body.gain(shield.dt)), offset, *body.reach

    def reset(self, mask, state=None):
        """Forget the warm start of the sub-envs in ``mask`` (``Shield.reset``)."""
        self.buffers[14][mask] = False
        self.buffers[17][mask] = False  # dynamic mode: the next reach is centred on the measured velocity

    def begin(self, mask, actions):
        """A new control step for the sub-envs in ``mask``: their decision logs start empty."""
        total, count, correction, active, feasible, fallbacks = self.logs
        total[mask], count[mask], correction[mask] = 0.0, 0, 0.0
        active[mask], feasible[mask], fallbacks[mask] = False, True, 0
        self._actions[mask] = actions[mask]

    def advance(self, arrays, robot, chain):
        _advance(arrays, robot, chain, self.consts, self.buffers, self.logs)

    def problem(self, i: int, command) -> QPProblem:
        """Sub-env i's waiting projection QP (as ``Shield.problem`` builds it)."""
        lb, ub, G, h, scale, ids, rows = self.buffers[:7]
        p, n = int(rows[i]), lb.shape[1]
        return QPProblem(np.full(n, self.weight), 0.0 - self.weight * command, lb[i].copy(), ub[i].copy(),
                         np.zeros((0, n)), np.zeros(0), np.ones(0), G[i, :p].copy(), h[i, :p].copy(),
                         scale[i, :p].copy(), ids[i, :p].copy(), G.shape[1], {}, {"collision": slice(0, p)},
                         self.tracking_penalty, self.shield.dt)

    def resolve(self, i: int, state):
        """The exact solve sub-env i waits for (``EVENT_SOLVE``), written to its command; it then steps on."""
        kind = self.buffers[15][i]
        command = state.command[i]
        problem = self.problem(i, command)
        fallback = kind == SOLVE_FALLBACK
        solver = self.shield.exact if fallback else self.shield.solver
        qdot = solver.solve(problem).qdot
        self.fallbacks += fallback
        self.exact_solves += 1
        state.cmd[i] = qdot
        self.buffers[16][i] = qdot
        _log(i, state.cmd[i], command, self.consts[4], problem.violation(qdot) <= self.safe_within, int(fallback),
             self.logs)
        state.phase[i] = PHASE_STEP

    def summary(self, qdot_max) -> dict:
        """The shield's entries of the step's info (``_ShieldLog.summary``), one row per sub-env."""
        total, count, correction, active, feasible, fallbacks = self.logs
        safe = total / np.maximum(count, 1)[:, None] / qdot_max
        return {"action_nominal": self._actions.astype(np.float32), "action_safe": safe.astype(np.float32),
                "shield_correction": correction.copy(), "shield_active": active.copy(),
                "shield_feasible": feasible.copy(), "shield_fallbacks": fallbacks.copy()}

