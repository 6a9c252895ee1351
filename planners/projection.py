"""The shield's projection box, written once: ``project_box`` for the single env and the batched one.

For a recipe whose every part is compiled (recipes.is_shield_recipe) it is ``ProblemBuilder.box_if_free`` and
the first half of ``Shield.project`` in one compiled call: the box of the bound parts' kernels in order
(``bounds_packs``, compiled_bounds.narrow_all: eq. 10's, in dynamic mode the motors' one-step reach around the
last command, ``MotorLimit``, and any extra ``CompiledBounds``); the certified pre-screen (1) of eq. (7)'s pairs
(``_screen_by_reach``, or ``_collision_candidates`` for the squared metric) and of the whole-body world's
(``_world_candidates``); the rows that survive the exact screen (2), written to the buffers. No row: the
projection is the clip, in ``out``. ``Shield._box_if_free`` (DualArmEnv's substeps) and
``batch_shield._filter`` (the batched vector env's) both call it, with the same ``ShieldConstants``
(``shield_constants``: the shield in its mode, by name) and bound packs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from dualarm_env.kinematics import _point_jacobians
from dualarm_env.world import _world_candidates, _world_rows
from planners.compiled_bounds import narrow_all
from planners.contributors import (
    CompiledBounds,
    _clip_into,
    _collision_candidates,
    _collision_rows,
    _screen_by_reach,
    joint_point_lengths,
)


class ShieldConstants(NamedTuple):
    """What the compiled projection reads of a ``Shield`` in its mode, by name (flat: numba's parallel loops
    take no nesting), besides the bound parts' packs: each arm's point frames; the velocity limits (the
    decision log's scale); eq. (7)'s clearance, radii, gain,
    metric and screen; the objective's weight; whether the backend is exact; the RNN's settings (``_tick``);
    the points' reach per joint (``joint_point_lengths``); what counts as feasible; the whole-body rows' world arrays, clearance, gain, first row id and reach."""

    f1: np.ndarray
    f2: np.ndarray
    qdot_max: np.ndarray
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
    safe_within: float
    world_pairs: np.ndarray
    world_radii: np.ndarray
    world_pieces: np.ndarray
    body_clearance: float
    body_K: float
    body_offset: int
    body_reach1: np.ndarray
    body_reach2: np.ndarray


class RowBuffers(NamedTuple):
    """Where ``project_box`` writes for one env: the box, the kept rows (G, h, their scales and ids) and the
    screens' scratch (eq. 7's pair distances, per-joint speed bound, per-point bounds and candidates; the
    world's candidates and per-point bounds)."""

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


def shield_constants(shield, safe_within: float, tracking_penalty: float) -> ShieldConstants:
    """``shield`` (every part compiled, its dt known) in its current mode, as the compiled projection reads it;
    ``safe_within``: the mode's feasibility tolerance."""
    kinematics, collision, limit, solver = shield.kinematics, shield.collision, shield.limit, shield.solver
    exact = bool(solver.exact)
    rnn = (1.0, 0.0, 1e-3, 1.5, 1, 0.0, 1) if exact else (
        solver.safety_priority, solver.margin, solver.epsilon, solver.r_scale, solver.max_steps, solver.tol,
        solver.check_every)
    return ShieldConstants(
        kinematics.arms[0]._point_frames, kinematics.arms[1]._point_frames, limit.qdot_max, float(collision.clearance), collision.rho1, collision.rho2,
        float(collision.gain(shield.dt)), collision.squared, collision.screen, float(shield.objective.weight), exact,
        float(rnn[0]), float(rnn[1]), float(tracking_penalty), float(rnn[2]), float(rnn[3]), int(rnn[4]),
        float(rnn[5]), int(rnn[6]), *(shield._lengths or tuple(map(joint_point_lengths, kinematics.arms))),
        float(safe_within), *_world(shield))


def bounds_packs(builder, dt: float) -> tuple:
    """The packs of ``builder``'s bound parts at step dt, in the order they narrow the box."""
    return tuple(c.pack(dt) for c in builder.contributors if isinstance(c, CompiledBounds))


def _world(shield):
    """The whole-body rows' constants: the world's arrays (body.CollisionWorld; none: no pair), their
    clearance and gain in the shield's mode, their first row id (after eq. 7's arm pairs) and each arm's
    reach per joint (``BodyCollisionLimit.reach``)."""
    body, offset = shield.body, shield.collision.ineq_capacity
    if body is None:
        none = np.zeros(shield.robot.n)
        return *_no_pairs(shield._spec), 0.0, 1.0, offset, none, none
    return *body.world.arrays(), float(body.clearance), float(body.gain(shield.dt)), offset, *body.reach


_NO_PAIRS: dict[int, tuple] = {}  # id(spec) -> (spec, arrays): a world's arrays take ~10 ms to make


def _no_pairs(spec) -> tuple:
    """The arrays of ``spec``'s world without pairs (arm against arm only), made once per spec: a shield
    remakes its pack whenever its mode changes."""
    entry = _NO_PAIRS.get(id(spec))
    if entry is None or entry[0] is not spec:
        from dualarm_env.body import CollisionWorld

        entry = _NO_PAIRS[id(spec)] = (spec, CollisionWorld(spec, whole_body=False).arrays())
    return entry[1]


def row_buffers(shield, leading: tuple = ()) -> RowBuffers:
    """Fresh buffers for ``project_box`` (``leading``: (N,) for N sub-envs)."""
    n, collision = shield.robot.n, shield.collision
    a, b = collision.a, collision.b
    pairs = 0 if shield.body is None else len(shield.body.world)
    cap = collision.ineq_capacity + (0 if shield.body is None else shield.body.ineq_capacity)
    P1, P2 = (len(arm._point_frames) for arm in shield.kinematics.arms)
    L = leading
    return RowBuffers(np.zeros((*L, n)), np.zeros((*L, n)), np.zeros((*L, cap, n)), np.zeros((*L, cap)),
                      np.ones((*L, cap)), np.zeros((*L, cap), dtype=np.int64), np.zeros((*L, a, b)), np.zeros((*L, n)),
                      np.zeros((*L, a)), np.zeros((*L, b)), np.zeros((*L, cap), dtype=np.int64),
                      np.zeros((*L, max(1, pairs)), dtype=np.int64), np.zeros((*L, P1)), np.zeros((*L, P2)))


@njit(cache=True)
def project_box(c, bounds, q, target, last, has_last, p1, o1, z1, p2, o2, z2, world_dist, world_exact, buffers,
                out):
    """The box and the rows that can bind at q (module docstring; ``bounds``: the bound parts' packs;
    ``p*``, ``o*``, ``z*``: each arm's points, row 0 the end effector, joint origins and axes; ``last``: the
    shield's last command, when ``has_last``; ``world_*``: the world's distances at q, ``world.SharedDistances``). Returns how many
    rows were kept; none: clip(target) is in ``out``."""
    lb, ub, bf = buffers.lb, buffers.ub, buffers
    for j in range(q.shape[0]):
        lb[j], ub[j] = -np.inf, np.inf
    narrow_all(bounds, q, last, has_last, lb, ub)
    f1, f2, clearance, rho1, rho2, K, squared, screen = c.f1, c.f2, c.clearance, c.rho1, c.rho2, c.K, c.squared, c.screen
    k1, k2 = p1[1:], p2[1:]  # row 0: the end effectors
    if screen and not squared:  # the same candidates, most pairs without a square root
        count = _screen_by_reach(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, bf.vmax, bf.s1,
                                 bf.s2, bf.candidates, c.lengths1, c.lengths2)
    else:
        count = _collision_candidates(k1, o1, f1[1:], k2, o2, f2[1:], lb, ub, clearance, rho1, rho2, K, squared,
                                      screen, bf.dist, bf.vmax, bf.s1, bf.s2, bf.candidates)
    world = (c.world_pairs, c.world_radii, c.world_pieces)
    body = 0  # the whole-body rows' candidates (BodyCollisionLimit), by the same pre-screen
    if world[0].shape[0] > 0:
        body = _world_candidates(p1, o1, f1, p2, o2, f2, *world, world_dist, world_exact, c.body_reach1,
                                 c.body_reach2, c.body_clearance, c.body_K, lb, ub, screen, bf.vmax, bf.world_s1,
                                 bf.world_s2, bf.world_candidates)
    p = 0
    if not screen or count > 0 or body > 0:  # some row may bind: compose the rows (their Jacobians only now)
        J1, J2 = _point_jacobians(p1, o1, z1, f1), _point_jacobians(p2, o2, z2, f2)
        if not screen or count > 0:
            p = _collision_rows(k1, J1[1:], k2, J2[1:], bf.candidates, count, lb, ub, clearance, rho1, rho2, K,
                                squared, screen, bf.G, bf.h, bf.scale, bf.ids, 0, 0)
        if body > 0:
            p += _world_rows(p1, J1, p2, J2, *world, c.body_clearance, c.body_K, lb, ub, screen, bf.world_candidates,
                             body, bf.G, bf.h, bf.scale, bf.ids, p, c.body_offset)
    if p == 0:  # no row: the projection onto the box is a clip
        _clip_into(target, lb, ub, out)
    return p
