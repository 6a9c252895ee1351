"""SafetyShield: put the paper's constraints between any policy and a DualArmEnv."""

from __future__ import annotations

import gymnasium as gym

from dualarm_env.env import DualArmEnv, _shared_kinematics


class SafetyShield(gym.Wrapper):
    """``SafetyShield(env, backend="rnn")`` filters every action through ``planners.shield.Shield``.

    The filter runs inside the env at every physics substep (not once per RL step), so the discrete-time
    guarantee holds; ``info`` gains ``action_nominal``, ``action_safe``, ``shield_correction``,
    ``shield_active``, ``shield_feasible`` and ``shield_fallbacks``. Same as ``gym.make(id, shield=backend)``.
    """

    def __init__(self, env: gym.Env, backend: str = "rnn", **shield_kwargs):
        super().__init__(env)
        base = env.unwrapped
        if not isinstance(base, DualArmEnv):
            raise ValueError(f"SafetyShield wraps a DualArmEnv, got {type(base).__name__}")
        from planners.registry import solver_names
        from planners.shield import Shield

        if isinstance(backend, str) and backend not in solver_names():
            raise ValueError(f"backend must be one of {solver_names()}, got {backend!r}")
        if base.shield is not None:
            raise ValueError("this env already has a shield")
        base.shield = Shield(base.robot, backend=backend, dt=base.physics_dt, **shield_kwargs)
        base._shared_kinematics = _shared_kinematics(base.shield, base.robot)

    @property
    def shield(self):
        return self.env.unwrapped.shield
