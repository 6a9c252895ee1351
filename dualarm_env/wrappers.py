"""SafetyShield: put the paper's constraints between any policy and a DualArmEnv."""

from __future__ import annotations

import gymnasium as gym

from dualarm_env.env import SHIELD_BACKENDS, DualArmEnv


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
        if backend not in SHIELD_BACKENDS:
            raise ValueError(f"backend must be one of {SHIELD_BACKENDS}, got {backend!r}")
        if base.shield is not None:
            raise ValueError("this env already has a shield")
        from planners.shield import Shield

        base.shield = Shield(base.robot, backend=backend, dt=base.physics_dt, **shield_kwargs)

    @property
    def shield(self):
        return self.env.unwrapped.shield
