"""A planner as a policy: ``ExpertPolicy(env, planner)`` with SB3's ``predict`` signature.

It reads everything from the observation (joint angles, references), so it works on vectorised envs
and needs no access to the env's internals; the env only tells it the robot and the control step.

The observation and the action are float32, the env float64: a planner that keeps the joint limits
(``Planner.keeps_limits``) plans with the box that holds for every q within the observation's rounding
(one float32 spacing per joint, ``Planner.plan(q_resolution=)``), and the action is rounded towards the
inside of that box, so that the env's own command, ``float64(action) * qdot_max``, keeps eq. (10) for
the env's true joint angles: the expert never ends an episode on a joint limit by rounding.
"""

from __future__ import annotations

import warnings

import numpy as np

from planners.planner_registry import is_planner, make_planner, planner_names


class ExpertPolicy:
    """``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``.

    ``planner`` is any planner name (``planners.planner_names()``; ``solver=`` is its deprecated
    name). Each env of a batch gets its own
    warm-started planner; ``episode_start`` resets it. At a coarse control step dt the collision gain is
    min(K, 1/dt) (CollisionLimit), so that the sampled constraint stays stable.
    """

    def __init__(self, env, planner: str = "rnn", *, solver: str | None = None):
        if solver is not None:
            if planner != "rnn" and planner != solver:
                raise ValueError(f"pass planner= only (solver= is its deprecated name), got planner={planner!r} "
                                 f"and solver={solver!r}")
            warnings.warn("ExpertPolicy(solver=) is deprecated: it names a planner, pass planner=", DeprecationWarning,
                          stacklevel=2)
            planner = solver
        if not is_planner(planner):
            raise ValueError(f"planner must be one of {planner_names()}, got {planner!r}")
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        if hasattr(base, "single_observation_space"):  # a Gymnasium vector env: its sub-envs' template
            base = getattr(base, "template", None) or base.envs[0].unwrapped
        elif not hasattr(base, "observation_layout"):  # an SB3 VecEnv: ask its first env
            base = env.get_attr("unwrapped", indices=[0])[0]
        self.robot, self.planner, self.dt = base.robot, planner, base.control_dt
        self.world = getattr(base, "world", None)  # a whole-body env's: the planner keeps its pairs apart too
        self.layout = base.observation_layout
        self.observation_space, self.action_space = base.observation_space, base.action_space
        self._planners: list = []

    @property
    def solver(self) -> str:
        """Deprecated name of ``planner``."""
        warnings.warn("ExpertPolicy.solver is deprecated: read .planner", DeprecationWarning, stacklevel=2)
        return self.planner

    def _planner(self, i):
        while len(self._planners) <= i:
            self._planners.append(make_planner(self.planner, self.robot, world=self.world))
        return self._planners[i]

    def reset(self):
        for planner in self._planners:
            planner.reset()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation, dtype=float)
        size = self.observation_space.shape[0]
        if obs.ndim not in (1, 2) or obs.shape[-1] != size:
            raise ValueError(f"observation must have shape ({size},) or (batch, {size}) for this policy's env "
                             f"({self.robot.name}), got {obs.shape}")
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        actions = np.empty((batch.shape[0],) + self.action_space.shape, dtype=np.float32)
        m = self.robot.m
        _, _, qdot_max = self.robot.limits
        for i, (o, o_raw) in enumerate(zip(batch, np.asarray(observation).reshape(batch.shape))):
            planner = self._planner(i)
            if episode_start is not None and np.atleast_1d(episode_start)[i]:
                planner.reset()
            x_d = o[self.layout["x_d"]].reshape(2, m)
            xdot_d = o[self.layout["xdot_d"]].reshape(2, m)
            q_raw = o_raw[self.layout["q"]]
            resolution = np.spacing(np.abs(q_raw)).astype(float) if np.issubdtype(q_raw.dtype, np.floating) else 0.0
            result = planner.plan(o[self.layout["q"]], x_d, xdot_d, self.dt, q_resolution=resolution)
            actions[i] = action_within(result.qdot, qdot_max, *result.info.get("box", (None, None)))
        return (actions[0] if single else actions), state


def action_within(qdot, qdot_max, lb=None, ub=None, dtype=np.float32) -> np.ndarray:
    """The action (``dtype``, in [-1, 1]) whose command ``float64(action) * qdot_max`` is nearest ``qdot``
    and, given a box [lb, ub] (which ``qdot`` meets), inside it: the rounded action is moved by one spacing
    towards the inside where rounding took the command out."""
    action = np.clip(np.asarray(qdot, dtype=float) / qdot_max, -1.0, 1.0).astype(dtype)
    if lb is None:
        return action
    lb, ub = np.maximum(lb, -qdot_max), np.minimum(ub, qdot_max)
    for _ in range(4):  # one spacing is enough: rounding moved the command by at most half of one
        command = action.astype(float) * qdot_max
        low, high = command < lb, command > ub
        if not (low.any() or high.any()):
            break
        action[low] = np.nextafter(action[low], dtype(1.0))
        action[high] = np.nextafter(action[high], dtype(-1.0))
    return action
