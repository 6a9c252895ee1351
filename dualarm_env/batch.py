"""Compiled substeps of N sub-envs (the batched vector env, vector.py), numba only.

One call of ``advance`` runs every running sub-env through the substeps of its control step, in
parallel over sub-envs (``numba.prange``): in kinematic mode the exact integration q += qdot dt, then the
key-point distance, the covering-sphere gate and the joint limits: the safety monitor, written once for
``DualArmEnv`` (one sub-env) and the batched vector env (stepping.py). What numba cannot do stops a sub-env and
hands it back to Python, which answers and calls ``advance`` again (each sub-env resumes where it stopped):

- ``EVENT_CONTACT``: the covering spheres overlap, or (a whole-body env) come near a fixed link, an obstacle
  or a checked link of their own arm, so PyBullet must say which links touch (the sub-env's own client, as
  DualArmEnv asks its own; ``contact`` then holds the kinds as bits, ``KIND_BITS``);
- ``EVENT_SOLVE``: an action filter's turn in Python (an exact QP solve of planners' compiled shield, or a
  Python filter's every call: stepping.PythonFilters);
- ``EVENT_PHYSICS`` (dynamic mode): PyBullet's physics step of the sub-env's velocity motors, which sets
  the new q and qdot.

A sub-env's substep goes through phases: ``PHASE_FILTER`` (a filter's turn, skipped unshielded),
``PHASE_STEP`` (integrate the command), ``PHASE_MONITOR`` (check the new state).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from dualarm_env.body import WORLD_MARGIN
from dualarm_env.envelope import _apart
from dualarm_env.kinematics import ChainArrays, _chain_points, _min_pair_distance
from dualarm_env.native import call_void_2, load_f64, store_f64
from dualarm_env.safety import (
    BODY_COLLISION,
    COLLISION,
    JOINT_LIMIT,
    KINDS,
    OBSTACLE_COLLISION,
    VIOLATION_KINDS,
)
from dualarm_env.world import _world_bounds, _world_gate, distance_cache

PHASE_FILTER, PHASE_STEP, PHASE_MONITOR = 0, 1, 2
EVENT_NONE, EVENT_CONTACT, EVENT_SOLVE, EVENT_PHYSICS = 0, 1, 2, 3


def kind_bits(kinds) -> int:
    """The engine's answer (``Engine.contact_kinds``) as the kernels read it: each kind's bit at its column."""
    return sum(1 << kind.column for kind in VIOLATION_KINDS if kind.name in kinds)


class StateArrays(NamedTuple):
    """``BatchState``'s arrays as the kernels read them, by name (flat: numba's parallel loops take no
    nested tuples); ``world_*`` are ``world.distance_cache``'s five arrays."""

    q: np.ndarray
    qdot: np.ndarray
    command: np.ndarray
    cmd: np.ndarray
    sim_time: np.ndarray
    running: np.ndarray
    substep: np.ndarray
    phase: np.ndarray
    event: np.ndarray
    contact: np.ndarray
    counts: np.ndarray
    first: np.ndarray
    first_kind: np.ndarray
    min_distance: np.ndarray
    points1: np.ndarray
    points2: np.ndarray
    origins1: np.ndarray
    axes1: np.ndarray
    origins2: np.ndarray
    axes2: np.ndarray
    fk_valid: np.ndarray
    world_valid: np.ndarray
    world_ref1: np.ndarray
    world_ref2: np.ndarray
    world_dist: np.ndarray
    world_exact: np.ndarray
    world_face: np.ndarray


class RobotConstants(NamedTuple):
    """What the kernels need of the robot and the env (``robot_constants``), by name, flat: the physics step,
    the substeps per control step, whether a violation ends it, the key points' touching distance, the joint
    limits, the contact gate's radii and margin, the key points per arm, the mode, the whole-body world's
    arrays (``CollisionWorld.arrays``) and a C engine's pack (``Engine.kernel_pack``; ``NO_ENGINE``: none)."""

    dt: float
    n_substeps: int
    terminate: bool
    touch: float
    lower: np.ndarray
    upper: np.ndarray
    r1: np.ndarray
    r2: np.ndarray
    margin: float
    a: int
    b: int
    dynamic: bool
    world_pairs: np.ndarray
    world_radii: np.ndarray
    world_pieces: np.ndarray
    engine_addresses: np.ndarray
    engine_joints: np.ndarray
    engine_reach: np.ndarray
    engine_step: np.ndarray


class BatchState:
    """The sub-envs' state and the current control step's records, one row per sub-env; ``points*``,
    ``origins*``, ``axes*`` hold each sub-env's forward pass of the robot's whole envelope
    (``RobotSpec.enveloped``: the end effector, the key points, the covering spheres) at its current q,
    shared by the monitor, the contact gate and a filter (``fk_valid``: computed at this q), and ``world_*``
    the distances of the whole-body ``world``'s pairs at that q, shared by the monitor's gate and the filter's
    screen (``world_valid``: computed since the last forward pass; world.distance_cache)."""

    def __init__(self, robot, num_envs: int, world=None):
        chain = robot.enveloped.kinematics
        n, (n1, n2) = robot.n, chain.dofs
        P1, P2 = (len(arm._point_frames) for arm in chain.arms)
        self.q, self.qdot = np.zeros((num_envs, n)), np.zeros((num_envs, n))
        self.command = np.zeros((num_envs, n))  # the nominal velocity (action * qdot_max) of this step
        self.cmd = np.zeros((num_envs, n))  # what the current substep applies (the filter's output)
        self.sim_time = np.zeros(num_envs)
        self.running = np.zeros(num_envs, dtype=np.bool_)  # has substeps left in this control step
        self.substep = np.zeros(num_envs, dtype=np.int64)
        self.phase = np.zeros(num_envs, dtype=np.int64)
        self.event = np.zeros(num_envs, dtype=np.int64)
        self.contact = np.full(num_envs, -1, dtype=np.int64)  # PyBullet's answer at this substep (-1: not asked)
        self.counts = np.zeros((num_envs, len(KINDS)), dtype=np.int64)  # substeps in violation, per kind
        self.first = np.full((num_envs, len(KINDS)), -1, dtype=np.int64)  # first substep of each kind (-1: none)
        self.first_kind = np.full(num_envs, -1, dtype=np.int64)  # the kind seen first (-1: none)
        self.min_distance = np.full(num_envs, np.inf)
        self.points1, self.points2 = np.zeros((num_envs, P1, 3)), np.zeros((num_envs, P2, 3))
        self.origins1, self.axes1 = np.zeros((num_envs, n1, 3)), np.zeros((num_envs, n1, 3))
        self.origins2, self.axes2 = np.zeros((num_envs, n2, 3)), np.zeros((num_envs, n2, 3))
        self.fk_valid = np.zeros(num_envs, dtype=np.bool_)
        self.world_valid = np.zeros(num_envs, dtype=np.bool_)
        self.world_cache = distance_cache(robot, 0 if world is None else len(world), (num_envs,))

    def begin(self, mask, first_phase: int):
        """Start a control step for the sub-envs in ``mask``."""
        self.running[:] = mask
        self.substep[mask] = 0
        self.phase[mask] = first_phase
        self.event[mask] = EVENT_NONE
        self.contact[mask] = -1
        self.counts[mask] = 0
        self.first[mask] = -1
        self.first_kind[mask] = -1
        self.min_distance[mask] = np.inf

    def arrays(self) -> StateArrays:
        """The named pack the kernels take."""
        return StateArrays(self.q, self.qdot, self.command, self.cmd, self.sim_time, self.running, self.substep,
                           self.phase, self.event, self.contact, self.counts, self.first, self.first_kind,
                           self.min_distance, self.points1, self.points2, self.origins1, self.axes1, self.origins2,
                           self.axes2, self.fk_valid, self.world_valid, *self.world_cache)


NO_ENGINE = (np.zeros((0, 6), dtype=np.uint64), np.zeros((4, 0), dtype=np.int64), np.zeros((0, 0)),
             np.zeros(1, dtype=np.uint64))  # dynamic mode's physics stepped in Python (EVENT_PHYSICS)


def robot_constants(robot, physics_dt: float, n_substeps: int, terminate: bool, gate, dynamic: bool = False,
                    world=None, engine=None) -> tuple[RobotConstants, ChainArrays]:
    """What the kernels need of the robot and the env (``RobotConstants``: the contact gate is
    envelope.ContactGate, whose spheres follow the key points in the envelope's chain; ``world`` a
    body.CollisionWorld, none: no pair; ``engine`` an engine's ``kernel_pack``, stepped by the kernels in
    dynamic mode, None: the engine is asked in Python) and the envelope's chains (kinematics.py)."""
    lower, upper, _ = robot.limits
    a, b = (len(points) for points in robot.key_points)
    if len(gate.r1) + a + 1 != len(robot.enveloped.kinematics.arms[0]._point_frames):
        raise ValueError("the contact gate's spheres must be the envelope's points after the key points")
    if world is None or world.empty:
        from dualarm_env.body import CollisionWorld

        world = CollisionWorld(robot, whole_body=False)
    constants = RobotConstants(float(physics_dt), int(n_substeps), bool(terminate), float(2 * robot.envelope_radius),
                               lower, upper, gate.r1, gate.r2, float(gate.margin), a, b, bool(dynamic),
                               *world.arrays(), *(NO_ENGINE if engine is None else engine))
    return constants, robot.enveloped.kinematics.chain_arrays


class DecisionLogs(NamedTuple):
    """Each sub-env's filter decisions over the current control step, one row per sub-env: the sum of its
    commands, how many, the largest correction, whether any was active, whether all were feasible, the
    fallbacks (``log_summary`` gives the step's info entries)."""

    total: np.ndarray
    count: np.ndarray
    correction: np.ndarray
    active: np.ndarray
    feasible: np.ndarray
    fallbacks: np.ndarray


def decision_logs(num_envs: int, n: int) -> DecisionLogs:
    return DecisionLogs(np.zeros((num_envs, n)), np.zeros(num_envs, dtype=np.int64), np.zeros(num_envs),
                        np.zeros(num_envs, dtype=np.bool_), np.ones(num_envs, dtype=np.bool_),
                        np.zeros(num_envs, dtype=np.int64))


def begin_logs(logs: DecisionLogs, mask) -> None:
    """The sub-envs in ``mask`` start a control step with empty logs."""
    logs.total[mask], logs.count[mask], logs.correction[mask] = 0.0, 0, 0.0
    logs.active[mask], logs.feasible[mask], logs.fallbacks[mask] = False, True, 0


@njit(cache=True)
def log_decision(i, qdot, a, qdot_max, feasible, fallback, logs):
    """Sub-env i's decision: ``qdot`` for the nominal ``a``, its correction ||(qdot - a) / qdot_max||."""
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


def log_summary(logs: DecisionLogs, actions, qdot_max) -> dict:
    """The filter's entries of the step's info, one row per sub-env: the action that arrived, the mean safe
    action over the substeps, the largest correction, whether it acted, whether every decision was
    feasible, the fallbacks."""
    safe = logs.total / np.maximum(logs.count, 1)[:, None] / qdot_max
    return {"action_nominal": actions.astype(np.float32), "action_safe": safe.astype(np.float32),
            "shield_correction": logs.correction.copy(), "shield_active": logs.active.copy(),
            "shield_feasible": logs.feasible.copy(), "shield_fallbacks": logs.fallbacks.copy()}


@njit(cache=True)
def forward(i, state, chain):
    """Sub-env i's forward pass of the envelope at its q, into the state's buffers."""
    q, n1 = state.q, chain.n1
    _chain_points(q[i, :n1], chain.fixed_R1, chain.fixed_p1, chain.axes1, chain.point_frames1, chain.point_local1,
                  state.points1[i], state.origins1[i], state.axes1[i])
    _chain_points(q[i, n1:], chain.fixed_R2, chain.fixed_p2, chain.axes2, chain.point_frames2, chain.point_local2,
                  state.points2[i], state.origins2[i], state.axes2[i])
    state.fk_valid[i] = True
    state.world_valid[i] = False  # the world's distances are of the last q


@njit(cache=True)
def world_distances(i, state, world):
    """Sub-env i's distances of the world's pairs (``world._world_bounds``; ``world``: (pairs, radii,
    pieces)) at its q (after ``forward``), evaluated once per q; returns (dist, exact) for ``_world_gate``
    and ``_world_candidates``."""
    dist, exact = state.world_dist[i], state.world_exact[i]
    if not state.world_valid[i]:
        _world_bounds(state.points1[i], state.points2[i], *world, state.world_ref1[i], state.world_ref2[i], dist,
                      exact, state.world_face[i])
        state.world_valid[i] = True
    return dist, exact


@njit(cache=True)
def _record(i, kind, counts, first, first_kind, index):
    if counts[i, kind] == 0:
        first[i, kind] = index
        if first_kind[i] < 0:
            first_kind[i] = kind
    counts[i, kind] += 1


@njit(cache=True)
def env_phases(i, state, robot, chain, next_phase):
    """Sub-env i's ``PHASE_STEP`` and ``PHASE_MONITOR`` of its current substep; then its next substep starts
    at ``next_phase`` (or its control step ends). Returns ``EVENT_CONTACT`` or ``EVENT_PHYSICS`` when
    PyBullet must answer (``physics_done`` then moves the sub-env on to its monitor)."""
    q, qdot, cmd, sim_time, running, substep = state.q, state.qdot, state.cmd, state.sim_time, state.running, state.substep
    phase, contact, counts, first, first_kind = state.phase, state.contact, state.counts, state.first, state.first_kind
    p1, p2, valid, dt, a, b = state.points1[i], state.points2[i], state.fk_valid, robot.dt, robot.a, robot.b
    world = (robot.world_pairs, robot.world_radii, robot.world_pieces)  # body.CollisionWorld.arrays()
    if phase[i] == PHASE_STEP and robot.dynamic:
        if robot.engine_addresses.shape[0] == 0:  # the engine answers in Python
            return EVENT_PHYSICS
        engine_step(i, cmd[i], q[i], qdot[i], robot.engine_addresses, robot.engine_joints, robot.engine_reach,
                    robot.engine_step)
        sim_time[i] += dt
        phase[i] = PHASE_MONITOR
        contact[i] = -1
        valid[i] = False
    if phase[i] == PHASE_STEP:  # kinematic mode: the exact integration
        for j in range(q.shape[1]):
            q[i, j] = q[i, j] + cmd[i, j] * dt
            qdot[i, j] = cmd[i, j]
        sim_time[i] += dt
        phase[i] = PHASE_MONITOR
        contact[i] = -1
        valid[i] = False
    if not valid[i]:
        forward(i, state, chain)
    d = _min_pair_distance(p1, p2, 1, 1 + a, 1, 1 + b)  # the monitor: the key points
    state.min_distance[i] = min(state.min_distance[i], d)
    collided = d < robot.touch
    arms_possible = not collided and not _apart(p1[a:], robot.r1, p2[b:], robot.r2, robot.margin)  # the covering spheres
    world_possible = False
    if world[0].shape[0] > 0:  # the world's pairs: a contact with a fixed link, an obstacle or the own arm
        world_possible = _world_gate(p1, p2, *world, *world_distances(i, state, world), WORLD_MARGIN)
    if (arms_possible or world_possible) and contact[i] < 0:
        return EVENT_CONTACT
    kinds = contact[i] if arms_possible or world_possible else 0
    collided = collided or (arms_possible and kinds & (1 << COLLISION) != 0)
    violated = False
    if collided:
        _record(i, COLLISION, counts, first, first_kind, substep[i])
        violated = True
    for j in range(q.shape[1]):
        if q[i, j] < robot.lower[j] or q[i, j] > robot.upper[j]:
            _record(i, JOINT_LIMIT, counts, first, first_kind, substep[i])
            violated = True
            break
    if world_possible:
        for kind in (BODY_COLLISION, OBSTACLE_COLLISION):
            if kinds & (1 << kind):
                _record(i, kind, counts, first, first_kind, substep[i])
                violated = True
    substep[i] += 1
    phase[i] = next_phase
    if substep[i] >= robot.n_substeps or (violated and robot.terminate):
        running[i] = False
    return EVENT_NONE


@njit(cache=True)
def engine_step(i, command, q, qdot, addresses, joints, reach, step):
    """Sub-env i's physics period in a C engine, from the kernel (mujoco_engine.MuJoCoEngine.advance's
    arithmetic: each servo's command clipped to the change its effort can make at the joint's inertia, then
    ``mj_step``); its q and qdot after it."""
    data, qpos, qvel, ctrl, M, model = (addresses[i, 0], addresses[i, 1], addresses[i, 2], addresses[i, 3],
                                        addresses[i, 4], addresses[i, 5])
    for j in range(command.shape[0]):
        v = load_f64(qvel + np.uint64(8 * joints[1, j]))
        change = reach[i, j] / load_f64(M + np.uint64(8 * joints[3, j]))
        store_f64(ctrl + np.uint64(8 * joints[2, j]), min(max(command[j], v - change), v + change))
    call_void_2(step[0], model, data)
    for j in range(command.shape[0]):
        q[j] = load_f64(qpos + np.uint64(8 * joints[0, j]))
        qdot[j] = load_f64(qvel + np.uint64(8 * joints[1, j]))


def physics_done(state, i, q, qdot, dt):
    """Sub-env i's physics step is done (``EVENT_PHYSICS``: PyBullet gave q and qdot); its monitor is next
    (dynamic mode)."""
    state.q[i], state.qdot[i] = q, qdot
    state.sim_time[i] += dt
    state.phase[i] = PHASE_MONITOR
    state.contact[i] = -1
    state.fk_valid[i] = False


@njit(cache=True)
def _run(i, state, robot, chain):
    while state.running[i]:
        e = env_phases(i, state, robot, chain, PHASE_STEP)
        if e != EVENT_NONE:
            state.event[i] = e
            return


@njit(parallel=True, cache=True)
def advance(state, robot, chain):
    """Unshielded: every running sub-env's remaining substeps (the command is the nominal velocity), in
    parallel over sub-envs."""
    for i in prange(state.q.shape[0]):
        _run(i, state, robot, chain)


@njit(cache=True)
def _run_to_filter(i, state, robot, chain):
    while state.running[i]:
        if state.phase[i] == PHASE_FILTER:  # the filter answers in Python (stepping.PythonFilters)
            state.event[i] = EVENT_SOLVE
            return
        e = env_phases(i, state, robot, chain, PHASE_FILTER)
        if e != EVENT_NONE:
            state.event[i] = e
            return


@njit(parallel=True, cache=True)
def advance_to_filter(state, robot, chain):
    """Filtered in Python: every running sub-env's substeps until its filter's next turn (or an event)."""
    for i in prange(state.q.shape[0]):
        _run_to_filter(i, state, robot, chain)


@njit(parallel=True, cache=True)
def observe(q, chain, ee, distances):
    """End effectors (N, 2, 3) and key-point pair distances (N, a, b) after a control step (``chain``: the
    robot's own key points)."""
    n1 = chain.n1
    for i in prange(q.shape[0]):
        p1, p2 = np.empty((chain.point_frames1.shape[0], 3)), np.empty((chain.point_frames2.shape[0], 3))
        none = np.empty((0, 3))
        _chain_points(q[i, :n1], chain.fixed_R1, chain.fixed_p1, chain.axes1, chain.point_frames1, chain.point_local1,
                      p1, none, none)
        _chain_points(q[i, n1:], chain.fixed_R2, chain.fixed_p2, chain.axes2, chain.point_frames2, chain.point_local2,
                      p2, none, none)
        for c in range(3):
            ee[i, 0, c] = p1[0, c]
            ee[i, 1, c] = p2[0, c]
        for k in range(1, p1.shape[0]):
            for m in range(1, p2.shape[0]):
                d0, d1, d2 = p1[k, 0] - p2[m, 0], p1[k, 1] - p2[m, 1], p1[k, 2] - p2[m, 2]
                distances[i, k - 1, m - 1] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
