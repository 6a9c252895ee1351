"""One registry of robots: a robot module registers its RobotSpec (with its named scenarios) and its
Gymnasium id here, and everything else (``ENV_IDS``, the CLIs' choices, ``evaluate``, the benchmarks,
the tests) reads it. A new robot is one module plus its URDF:

    register_robot(MY_ROBOT, env_id="dualarm/MyRobot-v0")

A robot may have several ids, each with its own DualArmEnv defaults (``env_kwargs``): the built-in robots'
``-v1`` ids draw their random tasks inside the arms' reach (``task="random_within_reach"``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from dualarm_env.robots.spec import RobotSpec
from dualarm_env.validation import boolean, integer, text

MAX_EPISODE_STEPS = 250  # 10 s at the default 25 Hz control rate


@dataclass(frozen=True)
class EnvEntry:
    """What a Gymnasium id makes: a DualArmEnv of ``robot`` with ``env_kwargs`` as defaults."""

    robot: str
    max_episode_steps: int = MAX_EPISODE_STEPS
    env_kwargs: dict = field(default_factory=dict)


ROBOTS: dict[str, RobotSpec] = {}
ENV_ROBOTS: dict[str, str] = {}  # Gymnasium id -> robot name
ENV_ENTRIES: dict[str, EnvEntry] = {}  # Gymnasium id -> its entry
_LISTENERS: list[Callable[[str, EnvEntry], None]] = []  # called with each id registered (dualarm_env.registration)


def add_listener(listener: Callable[[str, EnvEntry], None]):
    """Call ``listener(env_id, entry)`` for every id registered from now on (once per listener)."""
    if listener not in _LISTENERS:
        _LISTENERS.append(listener)


def register_robot(spec: RobotSpec, env_id: str | None = None, max_episode_steps: int = MAX_EPISODE_STEPS,
                   overwrite: bool = False, env_kwargs: dict | None = None) -> RobotSpec:
    """Make ``spec`` available by name (``get_robot``) and, with ``env_id``, to ``gym.make(env_id)``, whose
    DualArmEnv gets ``env_kwargs`` (e.g. ``{"task": "random_within_reach"}``) as defaults beside ``robot``.

    The spec's fields were checked when it was built; here ``spec.validate()`` checks what needs the URDF
    (the arm chains, the covering spheres, collision-free starts), so a robot that registers is one the env,
    the planners and the shield can run; a ValueError names the robot, the field and what is wrong.
    """
    if not isinstance(spec, RobotSpec):
        raise TypeError(f"spec must be a RobotSpec, got {type(spec).__name__}")
    if env_id is not None:
        text("env_id", env_id)
    integer("max_episode_steps", max_episode_steps, 1, 10**9)
    boolean("overwrite", overwrite)
    env_kwargs = {} if env_kwargs is None else env_kwargs
    if not isinstance(env_kwargs, dict) or not all(isinstance(key, str) for key in env_kwargs):
        raise TypeError(f"env_kwargs must be a dict of DualArmEnv arguments, got {env_kwargs!r}")
    if "robot" in env_kwargs:
        raise ValueError("env_kwargs must not name the robot: the id's robot is spec")
    if env_kwargs and env_id is None:
        raise ValueError("env_kwargs need an env_id")
    if spec.name in ROBOTS and ROBOTS[spec.name] is not spec and not overwrite:
        raise ValueError(f"a robot named {spec.name!r} is already registered (pass overwrite=True to replace it)")
    if env_id is not None and env_id in ENV_ROBOTS and ENV_ROBOTS[env_id] != spec.name and not overwrite:
        raise ValueError(f"env id {env_id!r} already belongs to robot {ENV_ROBOTS[env_id]!r}")
    spec.validate()  # before anything is registered: a robot that fails leaves the registry as it was
    ROBOTS[spec.name] = spec
    if env_id is not None:
        ENV_ROBOTS[env_id] = spec.name
        ENV_ENTRIES[env_id] = entry = EnvEntry(spec.name, max_episode_steps, dict(env_kwargs))
        for listener in _LISTENERS:
            listener(env_id, entry)
    return spec


def register_variant(env_id: str, base_id: str, env_kwargs: dict) -> EnvEntry:
    """Register ``env_id``: ``base_id``'s robot, episode length and defaults with ``env_kwargs`` on top
    (a track of the benchmark, dualarm_env/tracks.py)."""
    text("env_id", env_id)
    if base_id not in ENV_ENTRIES:
        raise ValueError(f"base_id must be one of {env_ids()}, got {base_id!r}")
    base = ENV_ENTRIES[base_id]
    ENV_ROBOTS[env_id] = base.robot
    ENV_ENTRIES[env_id] = entry = EnvEntry(base.robot, base.max_episode_steps, {**base.env_kwargs, **env_kwargs})
    for listener in _LISTENERS:
        listener(env_id, entry)
    return entry


def get_robot(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise ValueError(f"robot must be one of {tuple(ROBOTS)}, got {name!r}")
    return ROBOTS[name]


def env_ids() -> tuple[str, ...]:
    """Every registered Gymnasium id of this library."""
    return tuple(ENV_ROBOTS)


def robot_of(env_id: str) -> RobotSpec:
    """The robot behind a registered id (``dualarm_env:`` prefix allowed)."""
    env_id = env_id.split(":")[-1]
    if env_id not in ENV_ROBOTS:
        raise ValueError(f"env id must be one of {env_ids()}, got {env_id!r}")
    return ROBOTS[ENV_ROBOTS[env_id]]
