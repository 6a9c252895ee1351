"""How an env finds its shield, without ``dualarm_env`` importing ``planners`` (which imports it).

A shield is any object with ``reset(env)`` and ``filter(env, qdot) -> (qdot_safe, info)``. A name
(``shield="rnn"``) is resolved through an entry point, the way Gymnasium resolves env ids: the string
``SHIELD_FACTORY`` names ``module:callable``, imported only when a name is used.
"""

from __future__ import annotations

import importlib

SHIELD_FACTORY = "planners.shield:make_shield"  # (robot, backend, dt) -> shield


def resolve_shield(shield, env, **options):
    """None, a shield object (returned as is), or a backend name made for ``env``'s robot and physics step
    (``options`` go to the factory)."""
    if shield is None:
        return None
    if isinstance(shield, str):
        module, name = SHIELD_FACTORY.split(":")
        return getattr(importlib.import_module(module), name)(env.robot, shield, env.physics_dt, **options)
    if callable(getattr(shield, "filter", None)) and callable(getattr(shield, "reset", None)):
        return shield
    raise ValueError(f"shield must be None, a backend name or an object with reset(env) and filter(env, qdot), "
                     f"got {shield!r}")
