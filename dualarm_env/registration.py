"""Every robot's ids in Gymnasium's registry: the ids registered so far, and each id ``register_robot``
adds later (a listener on the robot registry, which itself does not import gymnasium)."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from dualarm_env.robots import registry as robots

ENTRY_POINT = "dualarm_env.env:DualArmEnv"
VECTOR_ENTRY_POINT = "dualarm_env.vector:make_vector_env"  # gymnasium.make_vec(id, num_envs=N, ...)


def register_id(env_id: str, entry: robots.EnvEntry):
    """(Re-)register ``env_id`` with Gymnasium: a DualArmEnv of the entry's robot and defaults, and its vector
    env (dualarm_env/vector.py)."""
    if env_id in registry:
        del registry[env_id]
    register(id=env_id, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs={"robot": entry.robot, **entry.env_kwargs},
             max_episode_steps=entry.max_episode_steps)


def register_env_ids():
    """Register every id known now and every one added later (idempotent)."""
    for env_id, entry in robots.ENV_ENTRIES.items():
        register_id(env_id, entry)
    robots.add_listener(register_id)
