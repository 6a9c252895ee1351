"""The shield compiled for N sub-envs: ``Shield.batched(num_envs, state)`` (the batched vector env's filter).

Each sub-env's substep runs ``Shield.project`` with the same compiled kernels, its box and rows by the very
function the single env's fast path calls (planners/projection.py's ``project_box``): the bound parts'
kernels (eq. 10's; in dynamic mode the motors' one-step reach around the sub-env's last command, with the
mode's gains and margins; any extra ``CompiledBounds``), the certified pre-screen of eq. (7)'s pairs
(``_collision_candidates``'s, as ``_screen_by_reach`` decides it) and, when no pair can bind, the clip (the fast path); else the Jacobians, the
rows (``_collision_rows``), the RNN's warm-started solve (``_tick``, eq. 14) and the check of every row to
``FEASIBILITY_TOL``. What numba cannot do, an exact solve (an exact backend's every binding call, or the
RNN's rare miss, the fallback), is handed back to Python (``EVENT_SOLVE``) and solved by the shield's own
solvers. Each sub-env keeps its own warm start and its own per-step decision log.

Only a shield whose every part is compiled (``recipes.is_shield_recipe``: extra contributors only of
``CompiledBounds``), with the RNN in converged mode or an exact backend and no deadline, is compiled (either mode); for any other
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
    begin_logs,
    decision_logs,
    env_phases,
    forward,
    log_decision,
    log_summary,
    world_distances,
)
from dualarm_env.filters import MODES
from planners.problem import QPProblem, _violation
from planners.projection import (
    RowBuffers,
    ShieldConstants,
    bounds_packs,
    project_box,
    row_buffers,
    shield_constants,
)
from planners.recipes import is_shield_recipe
from planners.rnn import RNNSolver, _tick
from planners.solvers import FEASIBILITY_TOL, SAFE_WITHIN

SOLVE_EXACT, SOLVE_FALLBACK = 1, 2  # why a sub-env waits for Python: an exact backend, or the RNN missed a row


class ShieldBuffers(NamedTuple):
    """Each sub-env's projection problem and what it keeps between calls, one row per sub-env: first
    ``projection.RowBuffers``'s fields (the box, the rows with their scales and ids, the screens' scratch),
    then how many rows were kept, the RNN's warm start, why it waits for Python (``kind``) and the last
    command (the bound parts see it)."""

    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray
    h: np.ndarray
    scale: np.ndarray
    ids: np.ndarray
    dist: np.ndarray
    vmax: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    candidates: np.ndarray
    world_candidates: np.ndarray
    world_s1: np.ndarray
    world_s2: np.ndarray
    rows: np.ndarray
    warm_qdot: np.ndarray
    warm_by_id: np.ndarray
    has_warm: np.ndarray
    kind: np.ndarray
    last: np.ndarray
    has_last: np.ndarray


@njit(cache=True)
def _filter(i, state, chain, consts, bounds, buffers, logs):
    """Sub-env i's ``Shield.project`` at its q for its nominal command; its output goes to ``cmd[i]``.
    Returns ``EVENT_SOLVE`` when an exact solve must run in Python (the problem waits in the buffers)."""
    q, command, c_, b_ = state.q[i], state.command[i], consts, buffers
    n, last = q.shape[0], b_.last
    if not b_.has_last[i]:  # the bound parts see the last command (MotorLimit centres its reach on it): after a
        last[i] = state.qdot[i]  # reset, the measured velocity
        b_.has_last[i] = True
    if not state.fk_valid[i]:  # the envelope's forward pass at q (shared with the env's monitor)
        forward(i, state, chain)
    dist, exact = state.world_dist[i], state.world_exact[i]
    if c_.world_pairs.shape[0] > 0:  # at the distances the env's monitor evaluated at this q (the same world)
        dist, exact = world_distances(i, state, (c_.world_pairs, c_.world_radii, c_.world_pieces))
    rows = RowBuffers(b_.lb[i], b_.ub[i], b_.G[i], b_.h[i], b_.scale[i], b_.ids[i], b_.dist[i], b_.vmax[i], b_.s1[i],
                      b_.s2[i], b_.candidates[i], b_.world_candidates[i], b_.world_s1[i], b_.world_s2[i])
    out = state.cmd[i]
    p = project_box(c_, bounds, q, command, last[i], True, state.points1[i], state.origins1[i], state.axes1[i],
                    state.points2[i], state.origins2[i], state.axes2[i], dist, exact, rows, out)
    b_.rows[i] = p
    if p == 0:  # no row: the clip is in out
        last[i] = out
        log_decision(i, out, command, c_.qdot_max, True, 0, logs)
        return EVENT_NONE
    if c_.exact:
        b_.kind[i] = SOLVE_EXACT
        return EVENT_SOLVE
    H, c = np.empty(n), np.empty(n)
    for j in range(n):
        H[j] = c_.weight
        c[j] = 0.0 - c_.weight * command[j]
    lb, ub = rows.lb, rows.ub
    G, h, scale, ids = rows.G[:p], rows.h[:p], rows.scale[:p], rows.ids[:p]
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
    log_decision(i, out, command, c_.qdot_max, violation <= c_.safe_within, 0, logs)
    return EVENT_NONE


@njit(cache=True)
def _run(i, state, robot, chain, consts, bounds, buffers, logs):
    """Sub-env i's remaining substeps, each filtered before it is integrated (or until an event)."""
    phase, event = state.phase, state.event
    while state.running[i]:
        if phase[i] == PHASE_FILTER:
            e = _filter(i, state, chain, consts, bounds, buffers, logs)
            if e != EVENT_NONE:
                event[i] = e
                return
            phase[i] = PHASE_STEP
        e = env_phases(i, state, robot, chain, PHASE_FILTER)
        if e != EVENT_NONE:
            event[i] = e
            return


@njit(parallel=True, cache=True)
def _advance(state, robot, chain, consts, bounds, buffers, logs):
    """Every running sub-env's remaining substeps, in parallel over sub-envs."""
    for i in prange(state.q.shape[0]):
        _run(i, state, robot, chain, consts, bounds, buffers, logs)


def compilable(shield, kinematics=None, world=None) -> bool:
    """Whether ``shield`` is one ``BatchShield`` can run: every part compiled, a known mode, the RNN in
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
        n, collision = shield.robot.n, shield.collision
        self.tracking_penalty = shield.settings.tracking_penalty
        self.weight = float(shield.objective.weight)
        self.dynamic = shield.mode == "dynamic"
        self.safe_within = float(shield.dynamic.safe_within) if self.dynamic else SAFE_WITHIN
        self.consts: ShieldConstants = shield_constants(shield, self.safe_within, self.tracking_penalty)
        self.bounds = bounds_packs(shield.builder, shield.dt)  # the bound parts' kernels' packs, in order
        N, cap = num_envs, collision.ineq_capacity + (0 if shield.body is None else shield.body.ineq_capacity)
        self.buffers = ShieldBuffers(*row_buffers(shield, (N,)), rows=np.zeros(N, dtype=np.int64),
                                     warm_qdot=np.zeros((N, n)), warm_by_id=np.zeros((N, cap)),
                                     has_warm=np.zeros(N, dtype=np.bool_), kind=np.zeros(N, dtype=np.int64),
                                     last=np.zeros((N, n)), has_last=np.zeros(N, dtype=np.bool_))
        self.logs = decision_logs(N, n)
        self._actions = np.zeros((N, n))
        self.fallbacks = 0  # the RNN's exact fallbacks, over all sub-envs and calls
        self.exact_solves = 0  # exact solves run in Python (an exact backend's binding calls, and the fallbacks)

    def reset(self, mask, state=None):
        """Forget the warm start of the sub-envs in ``mask`` (``Shield.reset``)."""
        self.buffers.has_warm[mask] = False
        self.buffers.has_last[mask] = False  # the next call starts from the measured velocity

    def begin(self, mask, actions):
        """A new control step for the sub-envs in ``mask``: their decision logs start empty."""
        begin_logs(self.logs, mask)
        self._actions[mask] = actions[mask]

    def advance(self, arrays, robot, chain):
        count = self.logs.count
        before = int(count.sum())
        _advance(arrays, robot, chain, self.consts, self.bounds, self.buffers, self.logs)
        self.shield.calls += int(count.sum()) - before  # the shield counts its projections wherever they ran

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
        self.shield.calls += 1
        self.shield.fallbacks += int(fallback)
        state.cmd[i] = qdot
        self.buffers.last[i] = qdot
        log_decision(i, state.cmd[i], command, self.consts.qdot_max, problem.violation(qdot) <= self.safe_within, int(fallback),
             self.logs)
        state.phase[i] = PHASE_STEP

    def summary(self, qdot_max) -> dict:
        """The shield's entries of the step's info (``batch.log_summary``), one row per sub-env."""
        return log_summary(self.logs, self._actions, qdot_max)

