"""The physics seam: what a substep asks of an engine, for N sub-envs (``DualArmEnv`` is N = 1).

A substep asks an engine two things, through ``Engine``'s methods only:
- ``advance`` (dynamic mode): one physics period of some sub-envs under velocity commands, their new q and
  qdot. In kinematic mode the substep integrates q += qdot dt exactly itself (the env, or the compiled
  kernels of batch.py) and never asks.
- ``contact_kinds``: the violation kinds (safety.KINDS) of the penetrations at a sub-env's state, which in
  kinematic mode is the integrator's q, qdot, handed over with the question.
Everything else an env does with its engine (a reset's teleport, a frame, closing) goes through the same
object. ``PyBulletEngine`` answers with one PyBullet client per sub-env (``BulletSim``), ``MuJoCoEngine``
(mujoco_engine.py) with one ``MjData`` per sub-env of one model; an env picks one by name (``physics=``,
``ENGINES``), and a vector env widens its template's (``widened``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from dualarm_env.sim import BulletSim

ENGINES = ("pybullet", "mujoco")


def make_engine(name: str, robot, physics_dt: float, dynamic: bool = False, gravity: bool = True, world=None,
                gui: bool = False, payload: bool = False):
    """The engine ``name`` (one of ``ENGINES``) for one sub-env; ``payload``: its hands can carry one
    (``Engine.set_model``; MuJoCo only)."""
    if name == "mujoco":
        from dualarm_env.mujoco_engine import MuJoCoEngine

        return MuJoCoEngine(robot, physics_dt, dynamic=dynamic, gravity=gravity, world=world, gui=gui,
                            payload=payload)
    if payload:
        raise ValueError("payload needs physics='mujoco' (PyBullet's hands carry none)")
    if name != "pybullet":
        raise ValueError(f"physics must be one of {ENGINES}, got {name!r}")
    return PyBulletEngine(robot, physics_dt, dynamic=dynamic, gravity=gravity, world=world, gui=gui)


class Engine(Protocol):
    """The methods a substep and an env call on their physics (module docstring)."""

    num_envs: int
    dynamic: bool

    def reset(self, i: int, q: np.ndarray, qdot: np.ndarray) -> None:
        """Sub-env i starts at (q, qdot), its motors at rest."""

    def advance(self, indices: np.ndarray, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Dynamic mode: one physics period of the sub-envs ``indices`` under the velocity ``commands`` (one row
        each); their (q, qdot) after it, (len(indices), n) each."""

    def set_model(self, i: int, effort_scale: float, payload: float) -> None:
        """Sub-env i's motors at ``effort_scale`` times their efforts and ``payload`` kg at each hand
        (model_errors.py; dynamic mode)."""

    def motor_reach_scale(self, effort_scale: float, payload: float) -> np.ndarray:
        """(n,) per arm joint, the fraction of the model's acceleration its motor still gives at
        ``effort_scale`` with ``payload`` kg at each hand, at the worst state measured (a shield's
        ``motor_scale``); <= 0 where the motor cannot hold the payload."""

    def contact_kinds(self, i: int, q: np.ndarray, qdot: np.ndarray) -> set:
        """The violation kinds in contact at sub-env i's state ((q, qdot) in kinematic mode; the engine's own
        state in dynamic mode, where they are ignored)."""

    def show(self, i: int, q: np.ndarray, qdot: np.ndarray) -> None:
        """Sub-env i's engine holds its current state, for anyone who looks (a viewer, a test)."""

    def render(self, i: int, q: np.ndarray, qdot: np.ndarray, width: int, height: int, camera: dict,
               targets=None) -> np.ndarray:
        """An RGB frame (height, width, 3) of sub-env i at its current state."""

    def widened(self, num_envs: int) -> Engine:
        """An engine of the same kind and settings for ``num_envs`` sub-envs, whose sub-env 0 is this one's."""

    def close(self) -> None:
        """Release every sub-env's resources."""


class PyBulletEngine:
    """One PyBullet client per sub-env (``BulletSim``). In dynamic mode every client exists from the start;
    in kinematic mode a client is made when a sub-env first needs one (a possible contact, a frame), so
    most sub-envs of a batch never make one. ``first``: an existing client for sub-env 0."""

    name = "pybullet"

    def __init__(self, robot, physics_dt: float, num_envs: int = 1, dynamic: bool = False, gravity: bool = True,
                 world=None, gui: bool = False, first: BulletSim | None = None):
        self.robot, self.physics_dt, self.world = robot, physics_dt, world
        self.dynamic, self.gravity = bool(dynamic), bool(gravity)
        self.num_envs = int(num_envs)
        self._sims: list[BulletSim | None] = [first or self._new(gui)] + [None] * (self.num_envs - 1)
        if self.dynamic:
            for i in range(1, self.num_envs):
                self._sims[i] = self._new()

    def _new(self, gui: bool = False) -> BulletSim:
        return BulletSim(self.robot, self.physics_dt, gui=gui, dynamic=self.dynamic, gravity=self.gravity,
                         world=self.world)

    def sim(self, i: int) -> BulletSim:
        """Sub-env i's PyBullet client (made now if it has none), for what needs PyBullet itself."""
        if self._sims[i] is None:
            self._sims[i] = self._new()
        return self._sims[i]

    @property
    def sims(self) -> tuple:
        """Every sub-env's client, None where none was made yet."""
        return tuple(self._sims)

    def reset(self, i, q, qdot):
        if self._sims[i] is not None:  # a client made later takes the state it is asked at
            self._sims[i].set_state(np.array(q, dtype=float), np.array(qdot, dtype=float))

    def set_model(self, i, effort_scale, payload):
        if payload:
            raise ValueError("payload needs physics='mujoco' (PyBullet's hands carry none)")
        self.sim(i).effort_scale = float(effort_scale)

    def motor_reach_scale(self, effort_scale, payload):
        if payload:
            raise ValueError("payload needs physics='mujoco' (PyBullet's hands carry none)")
        return np.full(self.robot.n, float(effort_scale))

    def advance(self, indices, commands):
        n = self.robot.n
        q, qdot = np.empty((len(indices), n)), np.empty((len(indices), n))
        for row, i in enumerate(indices):
            sim = self._sims[i]
            sim.command_velocity(commands[row])
            q[row], qdot[row] = sim.step()
        return q, qdot

    def contact_kinds(self, i, q, qdot):
        sim = self.sim(i)
        if not self.dynamic:  # PyBullet takes the integrator's state only now (set_state's lazy)
            sim.set_state(np.array(q, dtype=float), np.array(qdot, dtype=float), lazy=True)
        return sim.contact_kinds()

    def show(self, i, q, qdot):
        if self._sims[i] is None:
            return
        if not self.dynamic:  # dynamic mode: the client holds the state (teleporting would reset its motors)
            self._sims[i].set_state(np.array(q, dtype=float), np.array(qdot, dtype=float), lazy=True)
        self._sims[i].flush()

    def render(self, i, q, qdot, width, height, camera, targets=None):
        self.sim(i)
        self.show(i, q, qdot)
        return self._sims[i].render(width, height, camera, targets)

    def widened(self, num_envs):
        return PyBulletEngine(self.robot, self.physics_dt, num_envs, dynamic=self.dynamic, gravity=self.gravity,
                              world=self.world, first=self.sim(0))

    def close(self):
        for sim in self._sims:
            if sim is not None:
                sim.close()
