"""What the library knows about one dual-arm robot: data, little code."""

from __future__ import annotations

import numbers
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from dualarm_env.kinematics import DualArmKinematics, KeyPoint
from dualarm_env.validation import CAMERA_KEYS, real, reals, sequence, text

ASSETS = Path(__file__).resolve().parents[1] / "assets"
# The references drawn in frames (arm 1, arm 2), RGBA: magenta and green, apart from every shipped robot's
# link colours (Baxter's dark red, the modular robot's orange and blue).
TARGET_COLOURS = ((0.9, 0.1, 0.9, 0.9), (0.1, 0.85, 0.2, 0.9))
TARGET_COLOUR_NAMES = ("magenta", "green")  # for captions


@dataclass(frozen=True)
class Scenario:
    """A named start state, its reference and the paper's run length.

    ``reference(ee0)`` builds the DualReference from the initial hand positions ee0 (2, m) (a hand that
    holds still holds where it starts). ``preference(state) -> (n,)`` is an optional self-motion
    preference, grad h(q) of the redundancy's secondary task; the planners of ``python -m evaluate`` add
    it with ``preference_weight`` (planners.SecondaryObjective; weight 0: the paper's objective alone).
    """

    q0: tuple[float, ...]
    reference: Callable  # ee0 (2, m) -> dualarm_env.references.DualReference
    duration: float  # seconds the paper runs it
    description: str = ""
    preference: Callable | None = None
    preference_weight: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "q0", reals("Scenario q0", self.q0))
        if not callable(self.reference):
            raise TypeError(f"Scenario reference must be a callable ee0 -> DualReference, got "
                            f"{type(self.reference).__name__} {self.reference!r}")
        real("Scenario duration", self.duration, 0.0, what="> 0 s")
        if not isinstance(self.description, str):
            raise TypeError(f"Scenario description must be a str, got {type(self.description).__name__}")
        if self.preference is not None and not callable(self.preference):
            raise TypeError(f"Scenario preference must be None or a callable state -> (n,), got "
                            f"{type(self.preference).__name__} {self.preference!r}")
        real("Scenario preference_weight", self.preference_weight)


@dataclass(frozen=True)
class RobotSpec:
    """One dual-arm robot. Joint vectors are ordered [arm 1; arm 2]; arm 1 tracks x_1d.

    Construction checks every field that needs no URDF parse (types, lengths, ranges, the joint limits
    against each other and the starts against the limits) and normalises sequences to tuples, ``urdf`` to
    a Path: a ValueError (TypeError for a wrong type) names the field, the first bad index and the value.
    ``validate()`` (run by ``register_robot``) adds the checks that read the URDF: the arm chains, the
    covering spheres and the collision-free starts.
    """

    name: str
    urdf: Path
    arm_joints: tuple[tuple[str, ...], tuple[str, ...]]
    ee_links: tuple[str, str]
    key_points: tuple[tuple[KeyPoint, ...], tuple[KeyPoint, ...]]
    envelope_radius: float  # r_1 = r_2 of the envelope spheres (m)
    safety_distance: float  # D = r_1 + r_2 + delta_d (m)
    task_axes: tuple[int, ...]  # world axes of the task space x_i in R^m
    q_lower: tuple[float, ...]  # the paper's angle limits (rad), both arms
    q_upper: tuple[float, ...]
    qdot_max: tuple[float, ...]  # the paper's velocity limits (rad/s), both arms
    scenarios: dict[str, Scenario]
    nominal_q: tuple[float, ...]  # centre of the randomised start states
    random_spread: float  # half-width (rad) of the randomised start states around nominal_q
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]]  # world box for observations
    camera: dict = field(default_factory=dict)  # default rgb_array camera (resetDebugVisualizerCamera terms)
    urdf_flags: tuple[str, ...] = ()  # pybullet URDF_* flag names to load with
    # deprecated: planners.register_robot_parameters(name, PlannerParameters(...)) (planners/parameters.py)
    planner: object = None
    # per arm, the radius of each key point's sphere; None: every one is envelope_radius (the paper's)
    point_radii: tuple[tuple[float, ...], tuple[float, ...]] | None = None
    # deprecated: planners.register_robot_parameters(name, motor_acceleration=...) (the shield's motor model)
    motor_acceleration: float | tuple[float, ...] | None = None
    # the covering spheres' spacing along a shape's axis, in units of its cross-section radius r
    # (envelope.py): smaller gives more, tighter spheres (slack r (hypot(1, s / 2) - 1): 12% of r at 1)
    cover_spacing: float = 1.0
    # the whole-body collision model (dualarm_env/body.py) derives which link pairs are allowed (not checked)
    # by MoveIt's setup-assistant rule; these pairs (name, name) are allowed on top of it, and these checked
    allowed_collisions: tuple[tuple[str, str], ...] = ()
    checked_collisions: tuple[tuple[str, str], ...] = ()

    def __post_init__(self):
        _check_fields(self)

    def validate(self) -> RobotSpec:
        """The checks that read the URDF; returns self. ``kinematics``: every arm joint a revolute joint with
        a non-zero axis on its arm's chain (root to ``ee_links``, revolute and fixed joints only), every
        key point's link on its arm's chain; ``enveloped``: every collision shape covered; the starts:
        ``nominal_q`` and every scenario's q0 keep every pair of the paper's key points at least D apart
        (``pair_distances() >= pair_safety_distances()``) and every pair of the shield's rows (with the
        covering spheres) its own distance. Each ValueError names the robot and what failed."""
        try:
            kinematics = self.kinematics
        except ET.ParseError as error:
            raise ValueError(f"robot {self.name!r}: urdf {str(self.urdf)!r} is not a readable URDF ({error})") from error
        except ValueError as error:
            raise ValueError(f"robot {self.name!r}: {error}") from error
        shield = self.enveloped
        starts = [("nominal_q", self.nominal_q)]
        starts += [(f"scenarios[{name!r}].q0", scenario.q0) for name, scenario in self.scenarios.items()]
        for label, q in starts:
            q = np.array(q, dtype=float)
            # the paper's key points (D), then the shield's rows that involve a covering sphere
            d, need = kinematics.state(q).pair_distances(), self.pair_safety_distances()
            self._check_start(label, self, d, need, d < need)
            if shield is not self:
                d, need = shield.kinematics.state(q).pair_distances(), shield.pair_safety_distances()
                a, b = (len(points) for points in self.key_points)
                covering = np.ones(d.shape, dtype=bool)
                covering[:a, :b] = False
                self._check_start(label, shield, d, need, covering & (d < need))
        return self

    def _check_start(self, label, spec, d, need, bad):
        if not bad.any():
            return
        k, m = np.unravel_index(np.argmin(np.where(bad, d - need, np.inf)), d.shape)

        def row(arm, index):
            own = len(self.key_points[arm])
            if index < own:
                return f"key point {index} of arm {arm + 1}"
            return (f"covering sphere {index - own} of arm {arm + 1} (link {spec.key_points[arm][index].link!r}, "
                    f"radius {spec.point_radii[arm][index]:.4f} m)")

        why = ("safety_distance D" if spec.point_radii is None else
               "their radii + safety_distance - 2 envelope_radius" + ("" if spec is self else ": the shield's row"))
        raise ValueError(f"robot {self.name!r}: {label} starts the arms too close: {row(0, k)} and {row(1, m)} are "
                         f"{d[k, m]:.4f} m apart, must keep >= {need[k, m]:.4f} m ({why})")

    @cached_property
    def kinematics(self) -> DualArmKinematics:
        return DualArmKinematics(self.urdf, self.arm_joints, self.ee_links, self.key_points)

    @cached_property
    def covering_spheres(self) -> list[tuple[tuple[KeyPoint, ...], np.ndarray]]:
        """Per arm, (centres, radii) of spheres that contain every collision shape of the arm, derived
        from the URDF (dualarm_env/envelope.py; ValueError naming a shape that cannot be covered)."""
        from dualarm_env.envelope import collision_spheres

        return collision_spheres(self)

    @cached_property
    def enveloped(self) -> RobotSpec:
        """This robot with its whole envelope as key points: the paper's key points, then the covering
        spheres of every collision shape of each arm (``covering_spheres``), each with its own radius
        (what the shield keeps apart)."""
        if self.point_radii is not None:  # already derived
            return self
        spheres = self.covering_spheres
        points = tuple(self.key_points[i] + spheres[i][0] for i in range(2))
        radii = tuple((self.envelope_radius,) * len(self.key_points[i]) + tuple(map(float, spheres[i][1]))
                      for i in range(2))
        with warnings.catch_warnings():  # the deprecated fields, if given, were reported for self already
            warnings.simplefilter("ignore", DeprecationWarning)
            return replace(self, key_points=points, point_radii=radii)

    @property
    def shield_robot(self) -> RobotSpec:
        """Deprecated name of ``enveloped``."""
        warnings.warn("RobotSpec.shield_robot is deprecated: use RobotSpec.enveloped", DeprecationWarning, stacklevel=2)
        return self.enveloped

    def pair_safety_distances(self) -> np.ndarray:
        """(a, b): the distance each key-point pair must keep, rho_k + rho_l + (D - 2 r): D for two of the
        paper's envelopes, the same clearance delta_d = D - 2 r between any two spheres."""
        a, b = (len(points) for points in self.key_points)
        if self.point_radii is None:
            return np.full((a, b), self.safety_distance)
        delta = self.safety_distance - 2 * self.envelope_radius
        return delta + np.add.outer(np.array(self.point_radii[0]), np.array(self.point_radii[1]))

    @property
    def n(self) -> int:
        return len(self.q_lower)

    @property
    def m(self) -> int:
        return len(self.task_axes)

    @property
    def limits(self):
        """(q_lower, q_upper, qdot_max) as float arrays."""
        return np.array(self.q_lower), np.array(self.q_upper), np.array(self.qdot_max)


def _check_fields(spec: RobotSpec) -> None:
    """``RobotSpec.__post_init__``: every check that needs no URDF parse, sequences stored as tuples."""

    def put(name, value):
        object.__setattr__(spec, name, value)

    text("name", spec.name)
    if not isinstance(spec.urdf, (str, os.PathLike)):
        raise TypeError(f"urdf must be a path (str or Path), got {type(spec.urdf).__name__} {spec.urdf!r}")
    if not Path(spec.urdf).is_file():
        raise ValueError(f"urdf must be an existing file, got {str(spec.urdf)!r}")
    put("urdf", Path(spec.urdf))

    arms = sequence("arm_joints", spec.arm_joints, 2, "one tuple of joint names per arm")
    arms = tuple(tuple(text(f"arm_joints[{i}][{j}]", name)
                       for j, name in enumerate(sequence(f"arm_joints[{i}]", arm, nonempty=True)))
                 for i, arm in enumerate(arms))
    seen = {}
    for i, arm in enumerate(arms):
        for j, name in enumerate(arm):
            if name in seen:
                raise ValueError(f"arm_joints[{i}][{j}] {name!r} is arm_joints{seen[name]} too: each joint must "
                                 f"belong to one arm, once")
            seen[name] = f"[{i}][{j}]"
    put("arm_joints", arms)
    n, what = len(seen), f"one per arm joint, {len(arms[0])} + {len(arms[1])}"
    put("ee_links", tuple(text(f"ee_links[{i}]", link)
                          for i, link in enumerate(sequence("ee_links", spec.ee_links, 2, "one link per arm"))))

    points = []
    for i, arm in enumerate(sequence("key_points", spec.key_points, 2, "one tuple of KeyPoints per arm")):
        arm = sequence(f"key_points[{i}]", arm, nonempty=True)
        for k, point in enumerate(arm):
            if not isinstance(point, KeyPoint):
                raise TypeError(f"key_points[{i}][{k}] must be a KeyPoint, got {type(point).__name__} {point!r}")
            text(f"key_points[{i}][{k}].link", point.link)
            reals(f"key_points[{i}][{k}].offset", point.offset, 3, what="x, y, z in the link's frame (m)")
        points.append(arm)
    put("key_points", tuple(points))

    r = real("envelope_radius", spec.envelope_radius, 0.0)
    D = real("safety_distance", spec.safety_distance, 0.0)
    if D < 2 * r:
        raise ValueError(f"safety_distance must be >= 2 * envelope_radius = {2 * r:g} (D = r_1 + r_2 + delta_d, "
                         f"delta_d >= 0), got {D!r}")
    axes = sequence("task_axes", spec.task_axes, nonempty=True)
    for i, axis in enumerate(axes):
        if isinstance(axis, bool) or not isinstance(axis, numbers.Integral) or axis not in (0, 1, 2):
            raise ValueError(f"task_axes[{i}] must be a world axis 0, 1 or 2 (x, y, z), got {axis!r}")
    if len(set(axes)) != len(axes):
        raise ValueError(f"task_axes must be distinct world axes, got {axes!r}")
    put("task_axes", tuple(int(axis) for axis in axes))

    lower = reals("q_lower", spec.q_lower, n, what=what)
    upper = reals("q_upper", spec.q_upper, n, what=what)
    for j in range(n):
        if not lower[j] < upper[j]:
            raise ValueError(f"q_upper[{j}] must be > q_lower[{j}] = {lower[j]:g}, got {upper[j]!r}")
    put("q_lower", lower)
    put("q_upper", upper)
    put("qdot_max", reals("qdot_max", spec.qdot_max, n, low=0.0, what=what))
    put("nominal_q", _inside_limits("nominal_q", spec.nominal_q, lower, upper, what))
    real("random_spread", spec.random_spread, 0.0, low_open=False)

    box = sequence("workspace", spec.workspace, 2, "the low corner, the high corner")
    low, high = (reals(f"workspace[{i}]", corner, 3, what="x, y, z (m)") for i, corner in enumerate(box))
    for a in range(3):
        if not low[a] < high[a]:
            raise ValueError(f"workspace[1][{a}] must be > workspace[0][{a}] = {low[a]:g}, got {high[a]!r}")
    put("workspace", (low, high))

    if not isinstance(spec.camera, dict):
        raise TypeError(f"camera must be a dict with keys from {CAMERA_KEYS}, got {type(spec.camera).__name__}")
    unknown = sorted(map(str, set(spec.camera) - set(CAMERA_KEYS)))
    if unknown:
        raise ValueError(f"camera keys must be among {CAMERA_KEYS}, got {unknown}")

    flags = tuple(text(f"urdf_flags[{i}]", name) for i, name in enumerate(sequence("urdf_flags", spec.urdf_flags)))
    if flags:
        try:  # the flags' values are pybullet's: checked where pybullet is installed (the core needs it not)
            from dualarm_env.sim import p  # pybullet, its banner silenced
        except ImportError:
            p = None
        for i, name in enumerate(flags):
            if not (name.startswith("URDF_") and (p is None or isinstance(getattr(p, name, None), int))):
                raise ValueError(f"urdf_flags[{i}] must name a pybullet URDF_* flag, got {name!r}")
    put("urdf_flags", flags)

    if spec.planner is not None:
        _deprecated("planner=", "planners.register_robot_parameters(name, PlannerParameters(...))")
        from planners.parameters import (
            PlannerParameters,  # the deprecated path only: the core needs no planners
        )

        if not isinstance(spec.planner, PlannerParameters):
            raise TypeError(f"planner must be a PlannerParameters, got {type(spec.planner).__name__} {spec.planner!r}")
    if spec.point_radii is not None:
        radii = sequence("point_radii", spec.point_radii, 2, "None or one tuple of radii per arm")
        put("point_radii", tuple(reals(f"point_radii[{i}]", radii[i], len(points[i]), low=0.0,
                                       what=f"one per key point of arm {i + 1}") for i in range(2)))
    if spec.motor_acceleration is not None:
        _deprecated("motor_acceleration=", "planners.register_robot_parameters(name, motor_acceleration=...)")
        if isinstance(spec.motor_acceleration, numbers.Real):
            real("motor_acceleration", spec.motor_acceleration, 0.0)
        else:
            put("motor_acceleration", reals("motor_acceleration", spec.motor_acceleration, n, low=0.0,
                                            what=f"one number for all joints or {what}"))
    real("cover_spacing", spec.cover_spacing, 0.0)
    for field_name in ("allowed_collisions", "checked_collisions"):
        pairs = sequence(field_name, getattr(spec, field_name), what="pairs of link names")
        put(field_name, tuple(
            tuple(text(f"{field_name}[{i}][{j}]", name)
                  for j, name in enumerate(sequence(f"{field_name}[{i}]", pair, 2, "two link names")))
            for i, pair in enumerate(pairs)))

    if not isinstance(spec.scenarios, dict):
        raise TypeError(f"scenarios must be a dict name -> Scenario, got {type(spec.scenarios).__name__}")
    for name, scenario in spec.scenarios.items():
        text("scenarios' names", name)
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenarios[{name!r}] must be a Scenario, got {type(scenario).__name__} {scenario!r}")
        _inside_limits(f"scenarios[{name!r}].q0", scenario.q0, lower, upper, what)


def _deprecated(what: str, instead: str) -> None:
    warnings.warn(f"RobotSpec({what}...) is deprecated (planner vocabulary, not the robot's): use {instead}",
                  DeprecationWarning, stacklevel=5)


def __getattr__(name):
    if name == "PlannerParameters":  # moved to planners.parameters; the old import keeps working
        warnings.warn("dualarm_env.PlannerParameters is deprecated: use planners.PlannerParameters",
                      DeprecationWarning, stacklevel=2)
        from planners.parameters import PlannerParameters

        return PlannerParameters
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _inside_limits(name, q, lower, upper, what) -> tuple[float, ...]:
    q = reals(name, q, len(lower), what=what)
    for j, value in enumerate(q):
        if not lower[j] <= value <= upper[j]:
            raise ValueError(f"{name}[{j}] must be in [q_lower[{j}], q_upper[{j}]] = [{lower[j]:g}, {upper[j]:g}], "
                             f"got {value!r}")
    return q
