"""The whole robot's collision model: which pairs of links are checked, and the world the shield keeps apart.

Three classes of pairs are checked: arm against arm (every link of arm 1 against every link of arm 2, as
in the paper), ``arm_body`` (a link of an arm against a fixed link: the torso, the pedestal, a mount) and
``arm_self`` (two links of one arm). Pairs of two fixed links never move and are never checked. The pairs
of the last two classes that are *allowed* (not checked) are derived by the rule of MoveIt's setup
assistant, on the shapes PyBullet collides:

- ``adjacent``: joined by a joint, counting a link without collision geometry as a joint (its neighbours
  are adjacent to each other);
- ``default``: in contact at the robot's nominal configuration;
- ``always``: in contact in at least ``ALWAYS_FRACTION`` (95%, the setup assistant's default) of
  ``SAMPLES`` configurations drawn uniformly within the joint limits;
- ``never``: in contact in none of them;
- ``cover``: checked by the rules above, but the covering spheres that certify the pair (envelope.py)
  are closer than ``BODY_CLEARANCE + START_GAP`` at the nominal configuration already: near a joint their
  slack (a sphere reaches up to 12% of a cylinder's radius beyond it) leaves the shield no start to keep
  them apart from, so the pair is not kept apart, and says so (Baxter's upper shoulder and upper elbow,
  whose cylinders meet at the joint between them; the iiwa's link 5 and link 7, 1.3 mm apart).

"never" is a bet that sampling found every reachable contact: with N = 10,000 samples, a pair it allows is
in contact in fewer than 3 / N = 0.03% of configurations (95% confidence, the rule of three). On Baxter
the derived set stops changing by N = 5,000 (docs/robot-models.md). The robot's author overrides the rule
pair by pair, as an SRDF's ``disable_collisions`` does: ``RobotSpec.allowed_collisions`` are allowed
whatever the rule says (reason ``spec``), ``RobotSpec.checked_collisions`` checked whatever it says.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from dualarm_env.envelope import _mesh_vertices, _origin, collision_spheres
from dualarm_env.world import Pieces, SharedDistances, obstacles_of

SAMPLES = 10_000
ALWAYS_FRACTION = 0.95
SEED = 0
CLASSES = ("arm_body", "arm_self")
BODY_CLEARANCE = 0.005  # m every arm sphere keeps from a fixed link, an obstacle or a link of its own arm
START_GAP = 0.001  # m beyond BODY_CLEARANCE at a random start
# m: the monitor asks PyBullet about the world's pairs only when one comes this close (its spheres contain the
# shapes, and PyBullet reports a contact only at a penetration); below BODY_CLEARANCE, so that a shielded arm
# riding its clearance costs no query (tests/test_whole_body.py checks the detector against PyBullet itself)
WORLD_MARGIN = 0.002
BODY, OBSTACLE = 0, 1  # a static piece's group: the robot's fixed links, the user's obstacles


@dataclass(frozen=True)
class CollisionModel:
    """The robot's link pairs beyond arm against arm: ``checked`` maps each checked pair (sorted link
    names) to its class, ``allowed`` each allowed pair to its reason (module docstring); ``groups`` says
    what carries each link with collision geometry (0: arm 1, 1: arm 2, None: fixed)."""

    robot: str
    groups: dict
    checked: dict
    allowed: dict
    samples: int
    counts: dict  # pair -> configurations in contact, of ``samples`` (derived pairs only)


def _tree(urdf: Path):
    root = ET.parse(urdf).getroot()
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    return links, joints


def link_groups(robot) -> dict:
    """Each link with collision geometry -> the arm that carries it (0 or 1, through an arm joint above it)
    or None (a fixed link)."""
    links, joints = _tree(Path(robot.urdf))
    arm_of = {name: arm for arm, names in enumerate(robot.arm_joints) for name in names}
    groups = {}
    for name, node in links.items():
        if not node.findall("collision"):
            continue
        link, group = name, None
        while link in joints and group is None:
            group = arm_of.get(joints[link].get("name"))
            link = joints[link].find("parent").get("link")
        groups[name] = group
    return groups


def adjacent_pairs(robot) -> set:
    """Pairs of links with geometry joined by a joint, a link without geometry counting as a joint."""
    links, joints = _tree(Path(robot.urdf))
    neighbours = {name: set() for name in links}
    for child, joint in joints.items():
        parent = joint.find("parent").get("link")
        neighbours.setdefault(parent, set()).add(child)
        neighbours.setdefault(child, set()).add(parent)
    has_geometry = {name for name, node in links.items() if node.findall("collision")}
    for name in [n for n in neighbours if n not in has_geometry]:  # join its neighbours to each other
        around = neighbours.pop(name)
        for a in around:
            neighbours[a].discard(name)
            neighbours[a] |= around - {a}
    return {tuple(sorted((a, b))) for a in has_geometry for b in neighbours.get(a, ()) if b in has_geometry}


def _pair_class(groups, a, b):
    ga, gb = groups[a], groups[b]
    if ga is None and gb is None:
        return None  # fixed against fixed: never moves
    if ga is None or gb is None:
        return "arm_body"
    return "arm_self" if ga == gb else "arm_arm"


_DERIVED: dict = {}  # what the robot's collision shapes, limits and the rule's settings give, once per process


def _derived(robot, samples: int, seed: int, always_fraction: float):
    key = (robot.name, str(robot.urdf), Path(robot.urdf).stat().st_mtime_ns, robot.arm_joints, robot.q_lower,
           robot.q_upper, robot.nominal_q, robot.urdf_flags, robot.allowed_collisions, robot.checked_collisions,
           samples, seed, always_fraction)
    if key not in _DERIVED:
        _DERIVED[key] = _derive(robot, samples, seed, always_fraction)
    return _DERIVED[key]


def _derive(robot, samples: int, seed: int, always_fraction: float):
    from dualarm_env.sim import contact_sampler  # PyBullet: the shapes the env collides

    groups = link_groups(robot)
    given = {}
    for field_name, verdict in (("allowed_collisions", "spec"), ("checked_collisions", "checked")):
        for pair in getattr(robot, field_name):
            pair = tuple(sorted(pair))
            if not set(pair) <= set(groups) or _pair_class(groups, *pair) not in CLASSES:
                raise ValueError(f"robot {robot.name!r}: {field_name} pair {pair} must be two links with collision "
                                 f"geometry, at least one on an arm and not one on each (arm against arm is always "
                                 f"checked); links with geometry: {sorted(groups)}")
            given[pair] = verdict
    counts, default = contact_sampler(robot, samples, seed)
    adjacent = adjacent_pairs(robot)
    allowed, checked = {}, {}
    names = sorted(groups)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            kind = _pair_class(groups, a, b)
            if kind not in CLASSES:
                continue
            pair, seen = (a, b), counts.get((a, b), 0)
            if pair in given:
                (checked.__setitem__(pair, kind) if given[pair] == "checked" else allowed.__setitem__(pair, "spec"))
            elif pair in adjacent:
                allowed[pair] = "adjacent"
            elif pair in default:
                allowed[pair] = "default"
            elif seen >= always_fraction * samples:
                allowed[pair] = "always"
            elif seen == 0:
                allowed[pair] = "never"
            else:
                checked[pair] = kind
    for pair, gap in _cover_gaps(robot, checked).items():
        if gap < BODY_CLEARANCE + START_GAP and given.get(pair) != "checked":
            del checked[pair]
            allowed[pair] = "cover"
    return CollisionModel(robot.name, groups, checked, allowed, samples, dict(counts))


def _cover_gaps(robot, checked) -> dict:
    """Per checked link pair, the smallest gap (d - radii) between the covering spheres and pieces that
    certify it, at the nominal configuration."""
    model = CollisionModel(robot.name, link_groups(robot), checked, {}, 0, {})
    world = CollisionWorld(robot, model=model)
    state = robot.enveloped.kinematics.state(np.array(robot.nominal_q, dtype=float))
    gaps = world.signed_distances(state.arms[0].points, state.arms[1].points)
    out = {}
    for r, pair in enumerate(world.pair_links):
        out[pair] = min(out.get(pair, np.inf), float(gaps[r]))
    return out


def collision_model(robot, samples: int = SAMPLES, seed: int = SEED,
                    always_fraction: float = ALWAYS_FRACTION) -> CollisionModel:
    """The robot's collision model (module docstring), derived by sampling once per process and robot, the
    spec's own pairs (``allowed_collisions``, ``checked_collisions``) overriding the rule."""
    return _derived(robot, samples, seed, always_fraction)


def _fixed_link_frames(robot):
    """World frame (R, t) of every fixed link (non-arm joints at zero, as the simulator holds them)."""
    links, joints = _tree(Path(robot.urdf))
    frames = {}

    def frame(name):
        if name not in frames:
            if name not in joints:
                frames[name] = (np.eye(3), np.zeros(3))
            else:
                R0, t0 = frame(joints[name].find("parent").get("link"))
                Rj, tj = _origin(joints[name])
                frames[name] = (R0 @ Rj, R0 @ tj + t0)
        return frames[name]

    return {name: frame(name) for name in links}


def body_pieces(robot, pieces: Pieces):
    """Add the fixed links' collision shapes (world frame) to ``pieces``: boxes and meshes as polytopes
    (a mesh as its convex hull, what PyBullet collides), spheres, capsules, and cylinders as the capsule of
    the same radius and length (which contains them)."""
    links, _ = _tree(Path(robot.urdf))
    groups, frames = link_groups(robot), _fixed_link_frames(robot)
    for name, group in groups.items():
        if group is not None:
            continue
        R0, t0 = frames[name]
        for index, collision in enumerate(links[name].findall("collision")):
            Rs, ts = _origin(collision)
            R, t = R0 @ Rs, R0 @ ts + t0
            geometry = collision.find("geometry")
            shape = geometry[0] if geometry is not None and len(geometry) else None
            tag = None if shape is None else shape.tag
            if tag == "box":
                half = np.array([float(v) for v in shape.get("size").split()]) / 2
                pieces.box(R, t, half, name, BODY)
            elif tag == "sphere":
                pieces.swept(t, t, float(shape.get("radius")), name, BODY)
            elif tag in ("cylinder", "capsule"):
                half = float(shape.get("length")) / 2
                pieces.swept(t - half * R[:, 2], t + half * R[:, 2], float(shape.get("radius")), name, BODY)
            elif tag == "mesh":
                pieces.hull(_mesh_vertices(shape, Path(robot.urdf)) @ R.T + t, name, BODY)
            else:
                raise ValueError(f"robot {robot.name!r}: collision shape {index} of fixed link {name!r} must be a "
                                 f"box, sphere, cylinder, capsule or mesh, got {tag!r}")


class CollisionWorld:
    """What the whole-body check keeps apart besides arm against arm, for one robot and one env: the
    checked pairs of the robot's collision model (``whole_body``) and every arm link against every obstacle,
    at the level of the covering spheres of ``robot.enveloped`` (their point indices, row 0 the end
    effector). The compiled arrays (``arrays``) serve the monitor's gate and the shield's rows."""

    def __init__(self, robot, whole_body: bool = True, obstacles=(), clearance: float = BODY_CLEARANCE, model=None):
        self.robot, self.whole_body = robot, bool(whole_body)
        self.obstacles = obstacles_of(obstacles)
        self.clearance = float(clearance)
        self.model = (model or collision_model(robot)) if whole_body else None
        envelope = robot.enveloped
        spheres = collision_spheres(robot, with_links=True)
        self.radii = tuple(np.array(r, dtype=float) for r in ((0.0, *envelope.point_radii[i]) for i in range(2)))
        owners = []  # per arm, (point index, link) of each covering sphere
        for arm in range(2):
            first = 1 + len(robot.key_points[arm])
            owners.append([(first + j, link) for j, link in enumerate(spheres[arm][2])])
        self.pieces = Pieces()
        if whole_body:
            body_pieces(robot, self.pieces)
        for i, item in enumerate(self.obstacles):
            self.pieces.add_obstacle(item, f"obstacles[{i}]", OBSTACLE)
        checked = self.model.checked if whole_body else {}
        static, own, static_links, own_links = [], [], [], []
        for arm in range(2):
            for point, link in owners[arm]:
                for s, (label, group) in enumerate(zip(self.pieces.labels, self.pieces.groups)):
                    pair = tuple(sorted((link, label)))
                    if group == OBSTACLE or pair in checked:
                        static.append((arm, point, s))
                        static_links.append(pair if group != OBSTACLE else (link, label))
            for i, (point, link) in enumerate(owners[arm]):
                for other, other_link in owners[arm][i + 1:]:
                    pair = tuple(sorted((link, other_link)))
                    if other_link != link and pair in checked:
                        own.append((arm, point, other))
                        own_links.append(pair)
        self.pair_links = static_links + own_links  # per pair: the two links (or the link and obstacles[i])
        self.static_pairs = np.array(static, dtype=np.int64).reshape(-1, 3)
        self.self_pairs = np.array(own, dtype=np.int64).reshape(-1, 3)
        self.pair_groups = np.array([self.pieces.groups[s] for _, _, s in static] + [BODY] * len(own), dtype=np.int64)
        # the kernels' pairs (world._pair_geometry): (arm, k, piece, -1) then (arm, k, -1, m)
        self.pairs = np.array([(arm, k, s, -1) for arm, k, s in static] + [(arm, k, -1, m) for arm, k, m in own],
                              dtype=np.int64).reshape(-1, 4)
        size = max(len(r) for r in self.radii)
        self._radii = np.zeros((2, size))
        for arm in range(2):
            self._radii[arm, :len(self.radii[arm])] = self.radii[arm]
        self._pieces = self.pieces.arrays()
        self.distances = np.zeros(len(self))

    def __len__(self) -> int:
        return self.static_pairs.shape[0] + self.self_pairs.shape[0]

    @property
    def empty(self) -> bool:
        return len(self) == 0

    def arrays(self):
        """(pairs, radii, pieces): the kernels' input (world.py)."""
        return self.pairs, self._radii, self._pieces

    @cached_property
    def shared(self):
        """The distances at one configuration that the env's monitor and its shield share (world.SharedDistances)."""
        return SharedDistances(self)

    def signed_distances(self, p1, p2) -> np.ndarray:
        """Per pair (static pairs, then self pairs), d - rho (- rho') at the envelope's points p1, p2."""
        from dualarm_env.world import _world_distances

        _world_distances(p1, p2, *self.arrays(), self.distances)
        return self.distances

    def clear_at(self, q, margin: float = START_GAP) -> bool:
        """Whether every pair keeps its clearance + ``margin`` at configuration q (a random start's test)."""
        if self.empty:
            return True
        state = self.robot.enveloped.kinematics.state(np.asarray(q, dtype=float))
        d = self.signed_distances(state.arms[0].points, state.arms[1].points)
        return bool(np.all(d >= self.clearance + margin))
