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

from typing import NamedTuple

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


class ShieldConstants(NamedTuple):
    """What the compiled shield reads of a ``Shield`` in its mode, by name (flat: numba's parallel loops take
    no nesting): each arm's point frames; eq. (10)'s limits and gains; eq. (7)'s clearance, radii, gain,
    metric and screen; the objective's weight; whether the backend is exact; the RNN's settings (``_tick``);
    the points' reach per joint (``joint_point_lengths``); the motors' one-step reach (dynamic mode); what
    counts as feasible; the whole-body rows' world arrays, clearance, gain, first row id and reach."""

    f1: np.ndarray
    f2: np.ndarray
    q_lower: np.ndarray
    q_upper: np.ndarray
    qdot_max: np.ndarray
    alpha: np.ndarray
    clearance: float
    rho1: np.ndarray
    rho2: np.ndarray
    K: float
    squared: bool
    screen: bool
    weight: float
    exact: bool
    priority: float
    margin: float
    tracking_penalty: float
    epsilon: float
    r_scale: float
    max_steps: int
    tol: float
    check_every: int
    lengths1: np.ndarray
    lengths2: np.ndarray
    dynamic: bool
    reach: np.ndarray
    safe_within: float
    world_pairs: np.ndarray
    world_radii: np.ndarray
    world_pieces: np.ndarray
    body_clearance: float
    body_K: float
    body_offset: int
    body_reach1: np.ndarray
    body_reach2: np.ndarray


class ShieldBuffers(NamedTuple):
    """Each sub-env's projection problem and what it keeps between calls, one row per sub-env: the box, the
    rows (``rows`` of them) with their scales and ids, the pre-screen's scratch, the RNN's warm start, why it
    waits for Python (``kind``), the last command (dynamic mode's reach is centred on it) and the whole-body
    pre-screen's scratch."""

    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    h: np.ndarray
    scale: np.ndarray
    ids: np.ndarray
    rows: np.ndarray
    dist: np.ndarray
    vmax: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    candidates: np.ndarray
    warm_qdot: np.ndarray
    warm_by_id: np.ndarray
    has_warm: np.ndarray
    kind: np.ndarray
    last: np.ndarray
    has_last: np.ndarray
    world_candidates: np.ndarray
    world_s1: np.ndarray
    world_s2: np.ndarray


class ShieldLogs(NamedTuple):
    """Each sub-env's decisions over the current control step (``_ShieldLog``): the sum of its commands, how
    many, the largest correction, whether any was active, whether all were feasible, the fallbacks."""

    total: np.ndarray
    count: np.ndarray
    correction: np.ndarray
    active: np.ndarray
    feasible: np.ndarray
    fallbacks: np.ndarray


@njit(cache=True)
def _log(i, qdot, a, qdot_max, feasible, fallback, logs):
    """``_ShieldLog.add`` for sub-env i (dualarm_env/env.py): the correction is ``Shield.project``'s."""
    c = 0.0
    for j in range(qdot.shape[0]):
        logs.total[i, j] += qdot[j]
        d = (qdot[j] - a[j]) / qdot_max[j]
        c += d * d
    c = np.sqrt(c)
    logs.count[i] += 1
    logs.correction[i] = max(logs.correction[i], c)
    logs.active[i] |= c > 1e-6
    logs.feasible[i] &= feasible
    logs.fallbacks[i] += fallback


@njit(cache=True)
def _filter(i, state, chain, consts, buffers, logs):
    """Sub-env i's ``Shield.project`` at its q for its nominal command; its output goes to ``cmd[i]``.
    Returns ``EVENT_SOLVE`` when an exact solve must run in Python (the problem waits in the buffers)."""
    q, command, cmd, c_ = state.q[i], state.command[i], state.cmd, consts
    f1, f2, clearance, rho1, rho2, K, squared, screen = (c_.f1, c_.f2, c_.clearance, c_.rho1, c_.rho2, c_.K,
                                                         c_.squared, c_.screen)
    world = (c_.world_pairs, c_.world_radii, c_.world_pieces)
    b_ = buffers
    Gs, hs, scales, idss, vmaxs, s1s, s2s, cands = b_.G, b_.h, b_.scale, b_.ids, b_.vmax, b_.s1, b_.s2, b_.candidates
    last, has_last, world_cands = b_.last, b_.has_last, b_.world_candidates
    n = q.shape[0]
    lb, ub = b_.lb[i], b_.ub[i]
    for j in range(n):
        lb[j], ub[j] = -np.inf, np.inf
    _escape_bounds(q, c_.q_lower, c_.q_upper, c_.qdot_max, c_.alpha, lb, ub)
    if c_.dynamic:  # MotorLimit: the reach is centred on the last command (the measured velocity after a reset)
        if not has_last[i]:
            last[i] = state.qdot[i]
            has_last[i] = True
        _reachable_bounds(last[i], c_.reach, lb, ub)
    if not state.fk_valid[i]:  # the envelope's forward pass at q (shared with the env's monitor)
        forward(i, state, chain)
    p1, p2, o1, z1 = state.points1[i], state.points2[i], state.origins1[i], state.axes1[i]
    o2, z2 = state.origins2[i], state.axes2[i]
    k1, k2 = p1[1:], p2[1:]  # row 0: the end effectors
    if screen and not squared:  # the same candidates, most pairs without a square root
        count = _screen_by_reach(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, vmaxs[i], s1s[i],
                                 s2s[i], cands[i], c_.lengths1, c_.lengths2)
    else:
        count = _collision_candidates(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, squared,
                                      screen, b_.dist[i], vmaxs[i], s1s[i], s2s[i], cands[i])
    body = 0  # the whole-body rows' candidates (BodyCollisionLimit), by the same pre-screen
    if world[0].shape[0] > 0:  # at the distances the env's monitor evaluated at this q (the same world)
        body = _world_candidates(p1, o1, f1, p2, o2, f2, *world, *world_distances(i, state, world), c_.body_reach1,
                                 c_.body_reach2, c_.body_clearance, c_.body_K, lb, ub, screen, vmaxs[i], b_.world_s1[i],
                                 b_.world_s2[i], world_cands[i])
    p = 0
    if not screen or count > 0 or body > 0:  # some row may bind: compose the rows (their Jacobians only now)
        J1, J2 = _point_jacobians(p1, o1, z1, f1), _point_jacobians(p2, o2, z2, f2)
        if not screen or count > 0:
            p = _collision_rows(k1, J1[1:], k2, J2[1:], cands[i], count, lb, ub, clearance, rho1, rho2, K, squared,
                                screen, Gs[i], hs[i], scales[i], idss[i], 0, 0)
        if body > 0:
            p += _world_rows(p1, J1, p2, J2, *world, c_.body_clearance, c_.body_K, lb, ub, screen, world_cands[i], body,
                             Gs[i], hs[i], scales[i], idss[i], p, c_.body_offset)
    b_.rows[i] = p
    out = cmd[i]
    if p == 0:  # no row: the projection onto the box is a clip
        for j in range(n):
            out[j] = min(max(command[j], lb[j]), ub[j])
        last[i] = out
        _log(i, out, command, c_.qdot_max, True, 0, logs)
        return EVENT_NONE
    if c_.exact:
        b_.kind[i] = SOLVE_EXACT
        return EVENT_SOLVE
    H, c = np.empty(n), np.empty(n)
    for j in range(n):
        H[j] = c_.weight
        c[j] = 0.0 - c_.weight * command[j]
    G, h, scale, ids = Gs[i, :p], hs[i, :p], scales[i, :p], idss[i, :p]
    warm_qdot, warm_by_id, has_warm = b_.warm_qdot, b_.warm_by_id, b_.has_warm
    size = warm_by_id.shape[1]
    empty = np.zeros(0)
    network = warm_qdot[i].copy() if has_warm[i] else np.zeros(n)
    warm = warm_by_id[i].copy() if has_warm[i] else empty
    qdot, _, _, _, _, by_id, _, _ = _tick(network, empty, warm, ids, empty, scale, size, H, c, np.zeros((0, n)),
                                          empty, G, h, lb, ub, c_.priority, c_.margin, c_.tracking_penalty, 0.0,
                                          c_.epsilon, c_.r_scale, c_.max_steps, c_.tol, c_.check_every, empty, True)
    warm_qdot[i] = network
    warm_by_id[i] = by_id
    has_warm[i] = True
    violation = _violation(qdot, lb, ub, G, h)
    if violation > FEASIBILITY_TOL:
        b_.kind[i] = SOLVE_FALLBACK
        return EVENT_SOLVE
    out[:] = qdot
    last[i] = out
    _log(i, out, command, c_.qdot_max, violation <= c_.safe_within, 0, logs)
    return EVENT_NONE


@njit(cache=True)
def _run(i, state, robot, chain, consts, buffers, logs):
    """Sub-env i's remaining substeps, each filtered before it is integrated (or until an event)."""
    phase, event = state.phase, state.event
    while state.running[i]:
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
    for i in prange(state.q.shape[0]):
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
    return a is b or a.chain_arrays.same(b.chain_arrays)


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
        self.consts = ShieldConstants(kinematics.arms[0]._point_frames, kinematics.arms[1]._point_frames,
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
        self.buffers = ShieldBuffers(np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, cap, n)), np.zeros((N, cap)),
                        np.ones((N, cap)), np.zeros((N, cap), dtype=np.int64), np.zeros(N, dtype=np.int64),
                        np.zeros((N, a, b)), np.zeros((N, n)), np.zeros((N, a)), np.zeros((N, b)),
                        np.zeros((N, cap), dtype=np.int64), np.zeros((N, n)), np.zeros((N, cap)),
                        np.zeros(N, dtype=np.bool_), np.zeros(N, dtype=np.int64), np.zeros((N, n)),
                        np.zeros(N, dtype=np.bool_), np.zeros((N, max(1, 0 if shield.body is None else len(shield.body.world))), dtype=np.int64),
                        np.zeros((N, P1)), np.zeros((N, P2)))
        self.logs = ShieldLogs(np.zeros((N, n)), np.zeros(N, dtype=np.int64), np.zeros(N), np.zeros(N, dtype=np.bool_),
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
        self.buffers.has_warm[mask] = False
        self.buffers.has_last[mask] = False  # dynamic mode: the next reach is centred on the measured velocity

    def begin(self, mask, actions):
        """A new control step for the sub-envs in ``mask``: their decision logs start empty."""
        logs = self.logs
        logs.total[mask], logs.count[mask], logs.correction[mask] = 0.0, 0, 0.0
        logs.active[mask], logs.feasible[mask], logs.fallbacks[mask] = False, True, 0
        self._actions[mask] = actions[mask]

    def advance(self, arrays, robot, chain):
        _advance(arrays, robot, chain, self.consts, self.buffers, self.logs)

    def problem(self, i: int, command) -> QPProblem:
        """Sub-env i's waiting projection QP (as ``Shield.problem`` builds it)."""
        b_ = self.buffers
        lb, ub, G, h, scale, ids = b_.lb, b_.ub, b_.G, b_.h, b_.scale, b_.ids
        p, n = int(b_.rows[i]), lb.shape[1]
        return QPProblem(np.full(n, self.weight), 0.0 - self.weight * command, lb[i].copy(), ub[i].copy(),
                         np.zeros((0, n)), np.zeros(0), np.ones(0), G[i, :p].copy(), h[i, :p].copy(),
                         scale[i, :p].copy(), ids[i, :p].copy(), G.shape[1], {}, {"collision": slice(0, p)},
                         self.tracking_penalty, self.shield.dt)

    def resolve(self, i: int, state):
        """The exact solve sub-env i waits for (``EVENT_SOLVE``), written to its command; it then steps on."""
        kind = self.buffers.kind[i]
        command = state.command[i]
        problem = self.problem(i, command)
        fallback = kind == SOLVE_FALLBACK
        solver = self.shield.exact if fallback else self.shield.solver
        qdot = solver.solve(problem).qdot
        self.fallbacks += fallback
        self.exact_solves += 1
        state.cmd[i] = qdot
        self.buffers.last[i] = qdot
        _log(i, state.cmd[i], command, self.consts.qdot_max, problem.violation(qdot) <= self.safe_within, int(fallback),
             self.logs)
        state.phase[i] = PHASE_STEP

    def summary(self, qdot_max) -> dict:
        """The shield's entries of the step's info (``_ShieldLog.summary``), one row per sub-env."""
        logs = self.logs
        safe = logs.total / np.maximum(logs.count, 1)[:, None] / qdot_max
        return {"action_nominal": self._actions.astype(np.float32), "action_safe": safe.astype(np.float32),
                "shield_correction": logs.correction.copy(), "shield_active": logs.active.copy(),
                "shield_feasible": logs.feasible.copy(), "shield_fallbacks": logs.fallbacks.copy()}

