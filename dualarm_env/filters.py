"""Action filters (the shield's interface) and the registry that names them, without gymnasium or pybullet.

A filter is any object with (``ActionFilter``)

    reset(state)                      at the start of an episode
    filter(state, qdot) -> (qdot_safe, info)     at every physics substep

where ``state`` is a ``FilterState``: the joint positions and velocities, the velocity limits, the
physics step and the simulation mode, all a filter may read of the env.

The env's substeps (stepping.py: DualArmEnv's one sub-env and the batched vector env's N) run a filter
inside their compiled loop when the filter offers ``batched(num_envs, state, kinematics) -> BatchedFilter |
None`` (``BatchableFilter``): ``state`` a FilterState (the step and the mode), ``kinematics`` the chain whose
forward pass the env shares (the robot's envelope). The ``BatchedFilter`` holds every sub-env's filter
state. planners' shields offer it. A filter without it (or answering None, or a wrapper whose ``batched``
is another object's) is asked in Python at each substep; the vector env then steps DualArmEnvs instead, with
a warning.

A name (``gym.make(id, shield="rnn")``) is resolved in ``FILTERS``, which the package that provides
filters fills (``planners`` registers one per solver). A name not yet registered loads the installed
plugins of the entry-point group ``dualarm.filters`` first (``planners`` is one: see pyproject.toml),
so a lower layer never names an upper one.
"""

from __future__ import annotations

import importlib.metadata
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from dualarm_env.batch import BatchState, RobotConstants, StateArrays
    from dualarm_env.kinematics import ChainArrays, DualArmKinematics

MODES = ("kinematic", "dynamic")  # kinematic: q integrated from the command; dynamic: PyBullet's motors
ENTRY_POINTS = "dualarm.filters"  # plugins that register filters when loaded

#: name -> factory(robot, dt, **options) -> filter; filled by the packages that provide filters
FILTERS: dict[str, Callable] = {}


@dataclass
class FilterState:
    """What a filter sees of the env at a substep: ``q``, ``qdot`` (n,), ``qdot_max`` (n, read-only), ``dt``
    (the physics step, s), ``mode`` (one of ``MODES``) and ``world`` (the env's ``body.CollisionWorld``: the
    fixed links, the robot's own pairs and the obstacles a whole-body filter keeps apart; None: arm against
    arm only). Each env keeps one instance and updates its ``q`` and ``qdot`` before every ``reset`` and
    ``filter`` call."""

    q: np.ndarray
    qdot: np.ndarray
    qdot_max: np.ndarray
    dt: float
    mode: str
    world: object = None

    @property
    def physics_dt(self) -> float:  # the env's name for dt (filters written against the env read it)
        return self.dt


class ActionFilter(Protocol):
    """What an env's ``shield`` is: called with the env's ``FilterState`` at every physics substep."""

    def reset(self, state: FilterState) -> None:
        """An episode starts at ``state`` (forget what the last one left: warm starts, last commands)."""

    def filter(self, state: FilterState, qdot: np.ndarray) -> tuple[np.ndarray, dict]:
        """The velocity (n,) to apply this substep instead of the nominal ``qdot`` (n,), and the decision:
        optional ``correction`` (scaled by the velocity limits), ``active``, ``feasible``, ``fallback``
        (measured from the output where missing: stepping.PythonFilters)."""


class BatchedFilter(Protocol):
    """N sub-envs' filter inside the batched vector env's compiled loop (vector.py, batch.py); ``mask`` (N,)
    bool selects sub-envs, ``state`` is the env's ``batch.BatchState``."""

    def reset(self, mask: np.ndarray, state: BatchState) -> None:
        """The sub-envs in ``mask`` start an episode (``ActionFilter.reset``)."""

    def begin(self, mask: np.ndarray, actions: np.ndarray) -> None:
        """A control step starts for the sub-envs in ``mask``, with ``actions`` (N, n) in [-1, 1]."""

    def advance(self, arrays: StateArrays, robot: RobotConstants, chain: ChainArrays) -> None:
        """Every running sub-env's remaining substeps, each filtered before it is integrated, until each
        ends its control step or stops at an event (batch.py: ``EVENT_SOLVE`` is the filter's)."""

    def resolve(self, i: int, state: BatchState) -> None:
        """Answer sub-env i's ``EVENT_SOLVE`` in Python: write its command to ``state.cmd[i]``."""

    def summary(self, qdot_max: np.ndarray) -> dict:
        """The control step's filter entries of ``info``, one row per sub-env (``batch.log_summary``)."""


class BatchableFilter(ActionFilter, Protocol):
    """An ``ActionFilter`` the batched vector env can run compiled (planners' shields)."""

    def batched(self, num_envs: int, state: FilterState, kinematics: DualArmKinematics) -> BatchedFilter | None:
        """This filter for ``num_envs`` sub-envs sharing the forward pass of ``kinematics`` (the robot's
        envelope), or None when it cannot be compiled (the vector env then steps DualArmEnvs)."""


def register_filter(name: str, factory: Callable, overwrite: bool = False):
    """Make ``name`` a filter: ``factory(robot, dt, **options)`` returns an object with ``reset``/``filter``."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"name must be a non-empty string, got {name!r}")
    if not callable(factory):
        raise TypeError(f"factory must be callable (robot, dt, **options) -> filter, got {factory!r}")
    if name in FILTERS and FILTERS[name] is not factory and not overwrite:
        raise ValueError(f"filter {name!r} is already registered (pass overwrite=True to replace it)")
    FILTERS[name] = factory


_loaded_plugins = False


def _load_plugins():
    """Import every installed ``dualarm.filters`` plugin once (each registers its filters)."""
    global _loaded_plugins
    if _loaded_plugins:
        return
    _loaded_plugins = True
    for entry in importlib.metadata.entry_points(group=ENTRY_POINTS):
        try:
            entry.load()
        except Exception as error:  # noqa: BLE001 (one broken plugin leaves every other name usable)
            warnings.warn(f"the {ENTRY_POINTS} plugin {entry.name!r} ({entry.value}) failed to load: {error!r}",
                          RuntimeWarning, stacklevel=2)


def filter_names() -> tuple[str, ...]:
    """Every registered filter name (installed plugins loaded first)."""
    _load_plugins()
    return tuple(FILTERS)


def is_filter(obj) -> bool:
    return callable(getattr(obj, "filter", None)) and callable(getattr(obj, "reset", None))


def resolve_filter(shield, robot, dt: float, **options):
    """None, a filter object (returned as it is), or a registered name made for ``robot`` and the physics
    step ``dt`` (``options`` go to its factory)."""
    if shield is None:
        return None
    if isinstance(shield, str):
        if shield not in FILTERS:
            _load_plugins()
        if shield not in FILTERS:
            raise ValueError(f"shield must be None, one of {filter_names()} or an object with reset(state) and "
                             f"filter(state, qdot), got {shield!r}")
        return FILTERS[shield](robot, dt, **options)
    if is_filter(shield):
        return shield
    raise ValueError(f"shield must be None, one of {filter_names()} or an object with reset(state) and "
                     f"filter(state, qdot), got {shield!r}")
