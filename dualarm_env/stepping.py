"""The control step of N sub-envs, written once: ``DualArmEnv`` is its one-sub-env view and
``DualArmVectorEnv`` its N-sub-env one.

``SubEnvs`` holds every sub-env's state (batch.BatchState), engine rows, reference, model errors, delayed
actions and action filter, and does what a control step does: start an episode (``start``), run the
substeps (``advance``: the compiled kernels of batch.py, answering their events in Python), and build the
observation, reward, termination and ``info`` arrays (``step``, ``observe``). The filter is a
``filters.BatchedFilter``: a shield's compiled batch (planners' ``Shield.batched``), or ``PythonFilters``,
which runs any ``ActionFilter`` in Python at each substep the kernels hand it.
"""

from __future__ import annotations

import numpy as np

from dualarm_env import batch
from dualarm_env.envelope import ContactGate
from dualarm_env.filters import FilterState
from dualarm_env.model_errors import ActionDelay, Draw, start_episode
from dualarm_env.references import ReferenceBatch
from dualarm_env.safety import COST_KEYS, KINDS, VIOLATION_KINDS
from dualarm_env.tasks import TaskStream


class SubEnvs:
    """N sub-envs of one env's settings (``env``: a DualArmEnv, whose robot, task, rates, world and model
    errors every sub-env has) on ``engine`` (its rows the sub-envs), filtered by ``filter`` (None:
    unshielded)."""

    def __init__(self, env, num_envs: int, engine, filter=None):
        self.num_envs, self.engine = num_envs, engine
        self.robot, self.task, self.kinematics = env.robot, env.task, env.kinematics
        self.qdot_max, self.physics_dt = env.qdot_max, env.physics_dt
        self.terminate = env.terminate_on_violation
        self.state = batch.BatchState(self.robot, num_envs, env.world)
        #: PyBullet (or MuJoCo) is asked about contacts only where the covering spheres say one is possible
        self.gate = ContactGate(self.robot)
        # an engine the kernels can step themselves (MuJoCo's C library) is stepped inside them in dynamic mode
        pack = getattr(engine, "kernel_pack", None) if env.mode == "dynamic" else None
        self._constants = batch.robot_constants(self.robot, env.physics_dt, env.n_substeps, self.terminate,
                                                self.gate, env.mode == "dynamic", env.world, pack)
        self.references = ReferenceBatch(num_envs, self.robot.m)
        self.streams = [TaskStream(env.task_split) for _ in range(num_envs)]
        self.model_errors = env.model_errors  # drawn per sub-env at its reset
        self.model_draws = [Draw()] * num_envs
        self.delay = ActionDelay(num_envs, self.robot.n, self.model_errors.control_delay[1])
        self.last_action = np.zeros((num_envs, self.robot.n))
        self.contact_queries = 0  # substeps at which the engine was asked (the covering spheres overlapped)
        a, b = (len(points) for points in self.robot.key_points)
        self._ee, self._distances = np.zeros((num_envs, 2, 3)), np.zeros((num_envs, a, b))
        self._axes = list(self.robot.task_axes)
        self.observation_spec = env.observation_spec
        self.filter = None
        self.set_filter(filter)

    def set_filter(self, filter) -> None:
        """Filter every substep through ``filter`` (a ``BatchedFilter``; None: unshielded)."""
        self.filter = filter
        self._first_phase = batch.PHASE_STEP if filter is None else batch.PHASE_FILTER

    # ----------------------------------------------------------------------------------------------
    def start(self, i: int, rng: np.random.Generator, seeded: bool, chosen=None):
        """Sub-env i starts an episode: its task drawn from ``rng`` (the stream of its ``task_split``), its
        state, engine row, model errors (``chosen``, else drawn) and delayed actions reset; returns the
        task's reference. ``started`` then resets the filter of every sub-env started."""
        q0, reference = self.task.start(self.streams[i].generator(rng, seeded))
        state = self.state
        state.q[i], state.qdot[i], state.sim_time[i] = q0, 0.0, 0.0
        state.fk_valid[i] = False
        self.references.set(i, reference)
        self.engine.reset(i, q0, np.zeros_like(q0))
        self.model_draws[i] = start_episode(self.model_errors, self.engine, i, rng, chosen, self.model_draws[i])
        self.delay.reset([i], self.model_draws[i].control_delay)
        self.last_action[i] = 0.0
        return reference

    def started(self, mask) -> None:
        if self.filter is not None:
            self.filter.reset(mask, self.state)

    def place(self, i: int, q, qdot) -> None:
        """Put sub-env i at (q, qdot) (its engine's state is the caller's to set)."""
        self.state.q[i], self.state.qdot[i] = q, qdot
        self.state.fk_valid[i] = False

    # ----------------------------------------------------------------------------------------------
    def step(self, actions, stepping):
        """One control step of the sub-envs in ``stepping`` under ``actions`` (N, n) in [-1, 1]: observations,
        rewards, terminations and info arrays (rows outside ``stepping`` hold values of no meaning)."""
        self.advance(actions, stepping)
        obs, errors, info = self.observe(stepping, step=True)
        rewards = np.zeros(self.num_envs)
        rewards[stepping] = self.task.rewards(errors[stepping], actions[stepping], self.last_action[stepping])
        self.last_action[stepping] = actions[stepping]
        terminated = stepping & (self.state.first_kind >= 0) & self.terminate
        info["termination_reason"] = np.array([KINDS[k] if t else None for k, t in
                                               zip(self.state.first_kind, terminated)], dtype=object)
        return obs, rewards, terminated, info

    def advance(self, actions, stepping) -> None:
        """Every stepping sub-env through the substeps of one control step (batch.py), answering the
        kernels' events until none is left."""
        state = self.state
        arriving = self.delay(actions, stepping)  # what reaches each robot (model_errors.py)
        state.command[:] = arriving * self.qdot_max
        state.cmd[:] = state.command
        state.begin(stepping, self._first_phase)
        arrays, constants = state.arrays(), self._constants
        if self.filter is not None:
            self.filter.begin(stepping, arriving)
        while True:
            if self.filter is None:
                batch.advance(arrays, *constants)
            else:
                self.filter.advance(arrays, *constants)
            pending = np.flatnonzero(state.event)
            if not len(pending):
                return
            physics = pending[state.event[pending] == batch.EVENT_PHYSICS]
            if len(physics):  # every waiting sub-env's physics period in one call of the engine
                q, qdot = self.engine.advance(physics, state.cmd[physics])
                for row, i in enumerate(physics):
                    batch.physics_done(state, i, q[row], qdot[row], self.physics_dt)
            for i in pending:
                event = state.event[i]
                if event == batch.EVENT_CONTACT:
                    state.contact[i] = batch.kind_bits(self.engine.contact_kinds(i, state.q[i], state.qdot[i]))
                    self.contact_queries += 1
                elif event == batch.EVENT_SOLVE:
                    self.filter.resolve(i, state)
                state.event[i] = batch.EVENT_NONE

    def observe(self, mask, step: bool = False):
        """Observations (N, size), tracking errors (N, 2) and the info arrays of the sub-envs in ``mask``
        (rows outside it hold values of no meaning); ``step``: after a control step (its safety record and
        the filter's decisions), else after a reset."""
        state = self.state
        batch.observe(state.q, self.kinematics.chain_arrays, self._ee, self._distances)
        x_d, xdot_d = self.references(state.sim_time)
        ee = self._ee[:, :, self._axes]
        frame = {"q": state.q, "qdot": state.qdot, "ee": ee, "x_d": x_d, "xdot_d": xdot_d, "d": self._distances,
                 "in_flight": self.delay.in_flight()}
        obs = self.observation_spec.from_frame(frame)
        errors = np.linalg.norm(x_d - ee, axis=-1)
        info = {"tracking_error": errors}
        if step:
            costs = {kind.cost_key: (state.counts[:, kind.column] > 0).astype(float) for kind in VIOLATION_KINDS}
            info.update({"cost": sum(costs.values()), **costs,
                         "violations": {kind.name: {"substeps": state.counts[:, kind.column].copy(),
                                                    "first_substep": state.first[:, kind.column].copy()}
                                        for kind in VIOLATION_KINDS},
                         "min_distance": state.min_distance.copy()})
        else:
            info.update({"min_distance": self._distances.min(axis=(1, 2)), "cost": np.zeros(self.num_envs),
                         **{key: np.zeros(self.num_envs) for key in COST_KEYS},
                         "termination_reason": np.full(self.num_envs, None, dtype=object)})
        info["safety_distance"] = np.full(self.num_envs, self.robot.safety_distance)
        info["is_success"] = self.task.successes(errors)
        info["sim_time"] = state.sim_time.copy()
        if step and self.filter is not None:
            info.update(self.filter.summary(self.qdot_max))
        return obs, errors, info


def compiled_filter(filter, num_envs: int, state: FilterState, robot):
    """``filter``'s compiled batch for ``num_envs`` sub-envs sharing the forward pass of the robot's envelope
    (``filters.BatchableFilter.batched``), or None: it offers none, cannot be compiled as it is, or its
    ``batched`` is another object's (a wrapper delegating its attributes to a shield)."""
    batched = getattr(filter, "batched", None)
    if not callable(batched) or getattr(batched, "__self__", filter) is not filter:
        return None  # a wrapper that hands on another filter's batched() is asked in Python: its filter() runs
    return batched(num_envs, state, robot.enveloped.kinematics)


def row(info: dict, i: int) -> dict:
    """Sub-env i's entries of an info dict of arrays, as one env's ``info``: per-sub-env scalars become Python
    numbers, bools, strings or None; per-sub-env arrays their row."""
    out = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = row(value, i)
        elif value.ndim == 1:
            out[key] = value[i].item() if value.dtype != object else value[i]
        else:
            out[key] = value[i]
    return out


class PythonFilters:
    """Any ``ActionFilter`` (one per sub-env) as a ``BatchedFilter``: the kernels stop each sub-env at each of
    its substeps' filter phase (``batch.EVENT_SOLVE``), and ``resolve`` asks its filter in Python. The
    decision log is the compiled shield's (``batch.DecisionLogs``); a filter that reports no ``correction``
    (scaled by the velocity limits), ``active`` or ``feasible`` gets them measured from its output."""

    def __init__(self, filters, qdot_max, dt: float, mode: str, world=None):
        self.filters = list(filters)
        n = len(qdot_max)
        limits = np.array(qdot_max, dtype=float)
        limits.flags.writeable = False  # a filter cannot change the env's action scaling
        self.states = [FilterState(np.zeros(n), np.zeros(n), limits, dt, mode, world) for _ in self.filters]
        self.logs = batch.decision_logs(len(self.filters), n)
        self._actions = np.zeros((len(self.filters), n))

    def _state(self, i: int, state) -> FilterState:
        view = self.states[i]
        view.q, view.qdot = state.q[i].copy(), state.qdot[i].copy()
        return view

    def reset(self, mask, state) -> None:
        for i in np.flatnonzero(mask):
            self.filters[i].reset(self._state(i, state))

    def begin(self, mask, actions) -> None:
        batch.begin_logs(self.logs, mask)
        self._actions[mask] = actions[mask]

    def advance(self, arrays, robot, chain) -> None:
        batch.advance_to_filter(arrays, robot, chain)

    def resolve(self, i: int, state) -> None:
        command = state.command[i]
        qdot, decision = self.filters[i].filter(self._state(i, state), command)
        state.cmd[i] = qdot
        logs = self.logs
        correction = decision.get("correction")
        if correction is None:
            correction = float(np.linalg.norm((state.cmd[i] - command) / self.states[i].qdot_max))
        logs.total[i] += state.cmd[i]
        logs.count[i] += 1
        logs.correction[i] = max(logs.correction[i], correction)
        logs.active[i] |= bool(decision.get("active", correction > 1e-6))
        logs.feasible[i] &= bool(decision.get("feasible", True))
        logs.fallbacks[i] += int(decision.get("fallback", False))
        state.phase[i] = batch.PHASE_STEP

    def summary(self, qdot_max) -> dict:
        return batch.log_summary(self.logs, self._actions, qdot_max)
