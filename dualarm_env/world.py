"""What a whole-body check keeps the arms away from besides each other: static convex pieces (the robot's
fixed links, the obstacles a user places) and pairs of one arm's own links.

A static piece is one of two convex kinds, each with a point distance that never exceeds the true one:
- swept: the points within ``radius`` of the segment [a, b] (a sphere when a = b, a capsule otherwise;
  a URDF cylinder is covered by the capsule of its radius and length); exact;
- polytope: the intersection of half-spaces n_f . x <= o_f (a box: 6, a plane: 1, a mesh: its convex hull's
  facets, which is what PyBullet collides); the distance is max_f (n_f . x - o_f), exact where the
  nearest feature is a face and a lower bound near an edge or a vertex (the point is then farther away).
Every arm sphere (the covering spheres of ``RobotSpec.enveloped``, centre p, radius rho) is checked
against every static piece it may touch, and against the spheres of the links of its own arm it may touch
(``CollisionWorld``: which pairs, from the allowed-collision matrix, dualarm_env/body.py). A pair keeps
d - rho (- rho') >= ``clearance``; the rows of the shield (planners.contributors.BodyCollisionLimit) and the
monitor's contact gate (safety.py) read the same distances, evaluated once per configuration and only where a
bound from a reference configuration cannot decide (``_world_bounds``, ``SharedDistances``).

Obstacles are given in the world frame as dicts (or ``Obstacle``s):

    {"shape": "box", "position": [x, y, z], "half_extents": [hx, hy, hz], "rpy": [r, p, y]}   # rpy optional
    {"shape": "sphere", "position": [x, y, z], "radius": r}
    {"shape": "capsule", "start": [x, y, z], "end": [x, y, z], "radius": r}
    {"shape": "plane", "normal": [nx, ny, nz], "point": [x, y, z]}   # the solid half-space behind the normal
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from dualarm_env.kinematics import _rpy_matrix

SWEPT, POLYTOPE = 0, 1
OBSTACLE_SHAPES = ("box", "sphere", "capsule", "plane")
_FIELDS = {"box": ("position", "half_extents"), "sphere": ("position", "radius"),
           "capsule": ("start", "end", "radius"), "plane": ("normal",)}
_OPTIONAL = {"box": ("rpy",), "sphere": (), "capsule": (), "plane": ("point",)}
MAX_EXTENT = 100.0  # m: larger sizes or positions are refused (a typo, or the wrong unit)


@dataclass(frozen=True)
class Obstacle:
    """One user obstacle, checked (``obstacle(spec, index)`` builds one from a dict, naming bad fields)."""

    shape: str
    fields: tuple  # ((name, value), ...) as validated: vectors as tuples of floats, radii as floats

    def get(self, name, default=None):
        return dict(self.fields).get(name, default)

    def as_dict(self) -> dict:
        return {"shape": self.shape, **{k: (list(v) if isinstance(v, tuple) else v) for k, v in self.fields}}


def obstacle(spec, index: int = 0) -> Obstacle:
    """An ``Obstacle`` from a dict (module docstring) or an Obstacle; ValueError naming ``obstacles[index]``
    and the field that is missing, unknown or out of range."""
    where = f"obstacles[{index}]"
    if isinstance(spec, Obstacle):
        spec = spec.as_dict()
    if not isinstance(spec, dict):
        raise ValueError(f"{where} must be a dict with a 'shape' in {OBSTACLE_SHAPES}, got {spec!r}")  # noqa: TRY004
    shape = spec.get("shape")
    if shape not in OBSTACLE_SHAPES:
        raise ValueError(f"{where}.shape must be one of {OBSTACLE_SHAPES}, got {shape!r}")
    required, optional = _FIELDS[shape], _OPTIONAL[shape]
    missing = [name for name in required if name not in spec]
    if missing:
        raise ValueError(f"{where} ({shape}) needs the field(s) {missing}; a {shape} takes {required + optional}")
    unknown = sorted(set(spec) - {"shape", *required, *optional})
    if unknown:
        raise ValueError(f"{where} ({shape}) has unknown field(s) {unknown}; a {shape} takes {required + optional}")
    fields = []
    for name in required + tuple(o for o in optional if o in spec):
        value = spec[name]
        if name == "radius":
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= MAX_EXTENT):
                raise ValueError(f"{where}.radius must be a number in (0, {MAX_EXTENT}] m, got {value!r}")
            fields.append((name, float(value)))
            continue
        try:
            vector = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            vector = None
        if vector is None or vector.shape != (3,) or not np.all(np.isfinite(vector)):
            raise ValueError(f"{where}.{name} must be 3 finite numbers (x, y, z), got {value!r}")
        if name == "half_extents" and not np.all((vector > 0) & (vector <= MAX_EXTENT)):
            raise ValueError(f"{where}.half_extents must be 3 numbers in (0, {MAX_EXTENT}] m, got {value!r}")
        if name in ("position", "start", "end", "point") and not np.all(np.abs(vector) <= MAX_EXTENT):
            raise ValueError(f"{where}.{name} must lie within {MAX_EXTENT} m of the origin, got {value!r}")
        if name == "normal" and not np.linalg.norm(vector) > 1e-9:
            raise ValueError(f"{where}.normal must be a non-zero vector, got {value!r}")
        fields.append((name, tuple(float(v) for v in vector)))
    if shape == "capsule" and np.allclose(dict(fields)["start"], dict(fields)["end"]):
        raise ValueError(f"{where} (capsule): start and end coincide; use a sphere")
    return Obstacle(shape, tuple(fields))


def obstacles_of(specs) -> tuple[Obstacle, ...]:
    """The env's ``obstacles=`` argument (None or a sequence of dicts / Obstacles), checked."""
    if specs is None:
        return ()
    if isinstance(specs, (dict, Obstacle, str)) or not hasattr(specs, "__iter__"):
        raise ValueError(f"obstacles must be None or a list of obstacle dicts (shapes {OBSTACLE_SHAPES}), "
                         f"got {specs!r}")
    return tuple(obstacle(spec, i) for i, spec in enumerate(specs))


class Pieces:
    """Static convex pieces in the world frame, as the arrays the kernels read (module docstring); each
    piece has a label (a fixed link's name, ``obstacles[i]``) and a group (what it counts as)."""

    def __init__(self):
        self.kind, self.a, self.b, self.radius, self.planes, self.labels, self.groups = [], [], [], [], [], [], []

    def __len__(self):
        return len(self.kind)

    def _add(self, kind, a, b, radius, planes, label, group):
        self.kind.append(kind)
        self.a.append(np.asarray(a, dtype=float))
        self.b.append(np.asarray(b, dtype=float))
        self.radius.append(float(radius))
        self.planes.append(np.zeros((0, 4)) if planes is None else np.asarray(planes, dtype=float))
        self.labels.append(label)
        self.groups.append(group)

    def swept(self, a, b, radius, label, group):
        self._add(SWEPT, a, b, radius, None, label, group)

    def polytope(self, normals, offsets, label, group):
        normals = np.asarray(normals, dtype=float)
        norms = np.linalg.norm(normals, axis=1)
        planes = np.column_stack([normals / norms[:, None], np.asarray(offsets, dtype=float) / norms])
        centre = np.zeros(3)
        self._add(POLYTOPE, centre, centre, 0.0, planes, label, group)

    def box(self, rotation, centre, half, label, group):
        normals, offsets = [], []
        for axis in range(3):
            for sign in (1.0, -1.0):
                n = sign * rotation[:, axis]
                normals.append(n)
                offsets.append(n @ centre + half[axis])
        self.polytope(normals, offsets, label, group)

    def hull(self, vertices, label, group):
        from scipy.spatial import ConvexHull

        equations = np.unique(np.round(ConvexHull(np.asarray(vertices, dtype=float)).equations, 12), axis=0)
        self.polytope(equations[:, :3], -equations[:, 3], label, group)

    def add_obstacle(self, item: Obstacle, label: str, group):
        f = dict(item.fields)
        if item.shape == "sphere":
            self.swept(f["position"], f["position"], f["radius"], label, group)
        elif item.shape == "capsule":
            self.swept(f["start"], f["end"], f["radius"], label, group)
        elif item.shape == "box":
            self.box(_rpy_matrix(f.get("rpy", (0.0, 0.0, 0.0))), np.array(f["position"]), np.array(f["half_extents"]),
                     label, group)
        else:
            n = np.array(f["normal"]) / np.linalg.norm(f["normal"])
            self.polytope([n], [n @ np.array(f.get("point", (0.0, 0.0, 0.0)))], label, group)

    def arrays(self) -> np.ndarray:
        """The pieces packed in one float array (P, 9 + 4 F), a row per piece: kind, a (3), b (3), radius, the
        number of faces f, then f planes (n, o) (padded): one array to pass, whatever the pieces."""
        faces = max([len(planes) for planes in self.planes] + [1])
        out = np.zeros((len(self.kind), 9 + 4 * faces))
        for i, planes in enumerate(self.planes):
            out[i, :9] = (self.kind[i], *self.a[i], *self.b[i], self.radius[i], len(planes))
            out[i, 9:9 + 4 * len(planes)] = np.asarray(planes).ravel()
        return out


@njit(cache=True, inline="always")
def _piece_distance(x0, x1, x2, i, pieces):
    """(distance lower bound, unit direction away from the piece) from point x to static piece i. Scalar
    indexing only: a view or an array chosen per call would cost reference counting at every pair."""
    if pieces[i, 0] == SWEPT:
        d0, d1, d2 = pieces[i, 4] - pieces[i, 1], pieces[i, 5] - pieces[i, 2], pieces[i, 6] - pieces[i, 3]
        length2 = d0 * d0 + d1 * d1 + d2 * d2
        t = 0.0
        if length2 > 0.0:
            t = ((x0 - pieces[i, 1]) * d0 + (x1 - pieces[i, 2]) * d1 + (x2 - pieces[i, 3]) * d2) / length2
            t = min(max(t, 0.0), 1.0)
        u0, u1, u2 = x0 - pieces[i, 1] - t * d0, x1 - pieces[i, 2] - t * d1, x2 - pieces[i, 3] - t * d2
        norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if norm < 1e-12:
            return -pieces[i, 7], 0.0, 0.0, 1.0
        return norm - pieces[i, 7], u0 / norm, u1 / norm, u2 / norm
    best, f_best = _highest_face(x0, x1, x2, i, pieces)
    return best, pieces[i, f_best], pieces[i, f_best + 1], pieces[i, f_best + 2]


@njit(cache=True, inline="always")
def _face_value(x0, x1, x2, i, f, pieces):
    """n_f . x - o_f of polytope piece i's face at plane column f: a lower bound of its distance."""
    return pieces[i, f] * x0 + pieces[i, f + 1] * x1 + pieces[i, f + 2] * x2 - pieces[i, f + 3]


@njit(cache=True, inline="always")
def _highest_face(x0, x1, x2, i, pieces):
    """Polytope piece i's highest face at x: (its value, its plane column), the first of equal values."""
    best, f_best = -np.inf, 9
    for f in range(9, 9 + 4 * int(pieces[i, 8]), 4):
        value = _face_value(x0, x1, x2, i, f, pieces)
        if value > best:
            best, f_best = value, f
    return best, f_best


@njit(cache=True, inline="always")
def _pair_geometry(r, p1, p2, pairs, radii, pieces):
    """Pair r of the world: (arm, point k, other point or -1, d - radii, unit direction u). ``pairs`` rows are
    (arm, k, piece, -1) for a point against a static piece, (arm, k, -1, m) for two points of one arm;
    ``radii`` (2, points) each arm's sphere radii."""
    arm, k, piece, m = pairs[r, 0], pairs[r, 1], pairs[r, 2], pairs[r, 3]
    if arm == 0:
        x0, x1, x2 = p1[k, 0], p1[k, 1], p1[k, 2]
    else:
        x0, x1, x2 = p2[k, 0], p2[k, 1], p2[k, 2]
    if m < 0:
        d, u0, u1, u2 = _piece_distance(x0, x1, x2, piece, pieces)
        return arm, k, -1, d - radii[arm, k], u0, u1, u2
    if arm == 0:
        u0, u1, u2 = x0 - p1[m, 0], x1 - p1[m, 1], x2 - p1[m, 2]
    else:
        u0, u1, u2 = x0 - p2[m, 0], x1 - p2[m, 1], x2 - p2[m, 2]
    norm = max(math.sqrt(u0 * u0 + u1 * u1 + u2 * u2), 1e-12)
    return arm, k, m, norm - radii[arm, k] - radii[arm, m], u0 / norm, u1 / norm, u2 / norm


@njit(cache=True)
def _world_distances(p1, p2, pairs, radii, pieces, out):
    """Per checked pair (``_pair_geometry``), d - rho (- rho') at the envelope's points p1, p2 (row 0: the end
    effector), written into ``out`` unless it is empty; returns the smallest."""
    smallest, keep = np.inf, out.shape[0] > 0
    for r in range(pairs.shape[0]):
        _, _, _, d, _, _, _ = _pair_geometry(r, p1, p2, pairs, radii, pieces)
        if keep:
            out[r] = d
        smallest = min(smallest, d)
    return smallest


# --- the distances shared at one configuration: bounds from a reference, exact where a bound cannot tell ---------
REFERENCE_RADIUS = 0.02  # m: a sphere this far from its reference centre makes every pair's distance new
BOUND_TOL = 1e-9  # m: a bound decides only with this much to spare (far beyond the kernels' rounding)
NEAR_FACE = 0.05  # m: a polytope pair whose last highest face is farther at a new reference keeps that face's bound
# a polytope pair's rows: its nearest face's and those of up to two more faces within FACE_BAND of it (_world_rows)
FACE_BAND = 0.03  # m
FACE_ROWS = 3


def distance_cache(robot, pairs: int, leading: tuple = ()) -> tuple:
    """What ``_world_bounds`` keeps for one env (``leading``: (N,) for N sub-envs): each arm's reference sphere
    centres and how far each has moved since, (points, 4); each pair's distance at the reference and its bound
    or exact distance now, (2, pairs); whether now's is exact, (pairs,); a polytope pair's highest face when it
    was last evaluated exactly (its plane column), (pairs,). No reference yet: every centre at inf."""
    p1, p2 = (len(arm._point_frames) for arm in robot.enveloped.kinematics.arms)
    size = max(1, pairs)
    return (np.full((*leading, p1, 4), np.inf), np.full((*leading, p2, 4), np.inf), np.zeros((*leading, 2, size)),
            np.zeros((*leading, size), dtype=np.bool_), np.full((*leading, size), 9, dtype=np.int64))


class SharedDistances:
    """One env's distances of a ``CollisionWorld``'s pairs (``CollisionWorld.shared``) at the configuration last
    asked, shared by the monitor's gate and the shield's screen: ``at(state)`` (a state of the robot's
    ``enveloped.kinematics``; the kinematics hands the same state for the same q) gives ``_world_bounds``'s
    (dist, exact), evaluated once per state, exact where a reader needed it."""

    def __init__(self, world):
        self.world = world
        self.cache = distance_cache(world.robot, len(world))
        self._state = None

    def at(self, state):
        if state is not self._state:
            arms = state.arms
            _world_bounds(arms[0].points, arms[1].points, *self.world.arrays(), *self.cache)
            self._state = state  # held: its identity cannot pass to another state
        return self.cache[2], self.cache[3]

    def gate(self, state, margin: float) -> bool:
        """Whether some pair comes within ``margin`` at ``state`` (``_world_gate``)."""
        arms = state.arms
        return bool(_world_gate(arms[0].points, arms[1].points, *self.world.arrays(), *self.at(state), margin))


@njit(cache=True)
def _moved(points, reference):
    """How far each point is from its reference centre (into column 3); returns the farthest."""
    farthest = 0.0
    for k in range(points.shape[0]):
        d0, d1, d2 = points[k, 0] - reference[k, 0], points[k, 1] - reference[k, 1], points[k, 2] - reference[k, 2]
        reference[k, 3] = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        farthest = max(farthest, reference[k, 3])
    return farthest


@njit(cache=True)
def _world_bounds(p1, p2, pairs, radii, pieces, ref1, ref2, dist, exact, face):
    """Every pair's distance at p1, p2 as a lower bound (``dist[1]``, ``exact`` False), the distance at the
    reference minus how far its points moved since: each distance of ``_pair_geometry`` is 1-Lipschitz in each
    point (a face's n.x - o with |n| = 1, a segment's distance, two points' distance). When a sphere moved more
    than REFERENCE_RADIUS (or there is no reference) p1, p2 become the reference: every pair is evaluated
    exactly, except a polytope pair whose last highest face (``face``) is more than NEAR_FACE away, which
    keeps that face's value, a lower bound (one face instead of all). The monitor's gate and the shield's
    screen then evaluate only the pairs a bound cannot decide (``_evaluate``)."""
    if not max(_moved(p1, ref1), _moved(p2, ref2)) <= REFERENCE_RADIUS:  # no reference: inf (nan: exact too)
        for r in range(pairs.shape[0]):
            arm, k, piece = pairs[r, 0], pairs[r, 1], pairs[r, 2]
            if pairs[r, 3] < 0 and pieces[piece, 0] == POLYTOPE:  # scalar reads: see _pair_geometry
                x0, x1, x2 = (p1[k, 0], p1[k, 1], p1[k, 2]) if arm == 0 else (p2[k, 0], p2[k, 1], p2[k, 2])
                d = _face_value(x0, x1, x2, piece, face[r], pieces) - radii[arm, k]
                exact[r] = d <= NEAR_FACE
                if exact[r]:
                    best, face[r] = _highest_face(x0, x1, x2, piece, pieces)
                    d = best - radii[arm, k]
                dist[0, r] = dist[1, r] = d
                continue
            dist[0, r] = dist[1, r] = _pair_geometry(r, p1, p2, pairs, radii, pieces)[3]
            exact[r] = True
        for ref, points in ((ref1, p1), (ref2, p2)):
            for k in range(points.shape[0]):
                ref[k, 0], ref[k, 1], ref[k, 2], ref[k, 3] = points[k, 0], points[k, 1], points[k, 2], 0.0
        return
    for r in range(pairs.shape[0]):  # scalar reads only: an array chosen per pair would cost reference counts
        k, m = pairs[r, 1], pairs[r, 3]
        if pairs[r, 0] == 0:
            moved = ref1[k, 3] + (ref1[m, 3] if m >= 0 else 0.0)
        else:
            moved = ref2[k, 3] + (ref2[m, 3] if m >= 0 else 0.0)
        dist[1, r] = dist[0, r] - moved
        exact[r] = False


@njit(cache=True, inline="always")
def _evaluate(r, p1, p2, pairs, radii, pieces, dist, exact):
    """Pair r's exact distance now (``_pair_geometry``) in place of its bound. Called only where needed
    (``if not exact[r]``): an inlined call taking arrays costs their reference counts each time."""
    dist[1, r] = _pair_geometry(r, p1, p2, pairs, radii, pieces)[3]
    exact[r] = True


@njit(cache=True)
def _world_gate(p1, p2, pairs, radii, pieces, dist, exact, margin):
    """Whether some pair's distance (``_world_distances``) is <= margin, from the bounds of ``_world_bounds``
    (a pair whose bound exceeds the margin by BOUND_TOL is apart)."""
    for r in range(pairs.shape[0]):
        if dist[1, r] > margin + BOUND_TOL:
            continue
        if not exact[r]:
            _evaluate(r, p1, p2, pairs, radii, pieces, dist, exact)
        if dist[1, r] <= margin:
            return True
    return False


@njit(cache=True)
def _world_candidates(p1, o1, f1, p2, o2, f2, pairs, radii, pieces, dist, exact, reach1, reach2, clearance, K, lb, ub,
                      screen, vmax, s1, s2, candidates):
    """The world's pairs whose row a velocity in [lb, ub] might violate, by the certified pre-screen (1): a pair
    whose points' speed bounds (s_k, + s_m for a pair of one arm's points) cannot close K (d - clearance) is
    dropped. No Jacobian is needed. The distances are ``_world_bounds``'s at p1, p2; each arm's ``reach``
    (per joint, the longest ``joint_point_lengths``) bounds every s_k by sum_j reach_j vmax_j without a root,
    so a pair whose bound keeps K (d - clearance - BOUND_TOL) above it is dropped at once; the others get
    their exact distance, their points' exact bounds (once per point) and the screen's own arithmetic.
    Writes their indices to ``candidates``; returns how many (every pair unscreened)."""
    n1 = o1.shape[0]
    if not screen:
        for r in range(pairs.shape[0]):
            candidates[r] = r
        return pairs.shape[0]
    u1, u2 = 0.0, 0.0
    for j in range(lb.shape[0]):
        vmax[j] = max(abs(lb[j]), abs(ub[j]))
        if j < n1:
            u1 += reach1[j] * vmax[j]
        else:
            u2 += reach2[j - n1] * vmax[j]
    for k in range(s1.shape[0]):  # each point's exact bound, once needed
        s1[k] = -1.0
    for k in range(s2.shape[0]):
        s2[k] = -1.0
    count = 0
    for r in range(pairs.shape[0]):
        arm, k, m = pairs[r, 0], pairs[r, 1], pairs[r, 3]
        if (u1 if arm == 0 else u2) * (2.0 if m >= 0 else 1.0) <= K * (dist[1, r] - clearance - BOUND_TOL):
            continue
        if not exact[r]:
            _evaluate(r, p1, p2, pairs, radii, pieces, dist, exact)
        if arm == 0:  # the speed bounds, inline (a helper taking the arrays would cost reference counts)
            if s1[k] < 0.0:
                s1[k] = _speed_bound(k, p1, o1, f1, vmax, 0)
            if m >= 0 and s1[m] < 0.0:
                s1[m] = _speed_bound(m, p1, o1, f1, vmax, 0)
            speed = s1[k] + (s1[m] if m >= 0 else 0.0)
        else:
            if s2[k] < 0.0:
                s2[k] = _speed_bound(k, p2, o2, f2, vmax, n1)
            if m >= 0 and s2[m] < 0.0:
                s2[m] = _speed_bound(m, p2, o2, f2, vmax, n1)
            speed = s2[k] + (s2[m] if m >= 0 else 0.0)
        if speed > K * (dist[1, r] - clearance):
            candidates[count] = r
            count += 1
    return count


@njit(cache=True, inline="always")
def _keep_row(G, h, scale, ids, count, rhs, reach, norm, screen, row_id):
    """The tail of eq. (7)'s row ``count`` (its n entries in G, their squared norm ``norm``): dropped (2) when
    ``screen`` and no velocity in the box violates it (``reach`` <= rhs, exact), else written unit-norm with its
    scale and id. Returns the next row."""
    if screen and reach <= rhs:
        return count
    norm = max(math.sqrt(norm), 1e-12)
    for j in range(G.shape[1]):
        G[count, j] /= norm
    h[count] = rhs / norm
    scale[count] = norm
    ids[count] = row_id
    return count + 1


@njit(cache=True, inline="always")
def _near_faces(x0, x1, x2, i, pieces):
    """Polytope piece i's second and third highest faces at x (n_f . x - o_f, plane columns as
    ``_piece_distance`` reads them; -1: none), each only if within FACE_BAND of the highest."""
    f0, f1, f2 = -1, -1, -1
    v0, v1, v2 = -np.inf, -np.inf, -np.inf
    for f in range(9, 9 + 4 * int(pieces[i, 8]), 4):
        value = _face_value(x0, x1, x2, i, f, pieces)
        if value > v0:  # strictly: the first of equal values stays the highest, as in _piece_distance
            f2, v2, f1, v1, f0, v0 = f1, v1, f0, v0, f, value
        elif value > v1:
            f2, v2, f1, v1 = f1, v1, f, value
        elif value > v2:
            f2, v2 = f, value
    return (f1 if v1 >= v0 - FACE_BAND else -1), (f2 if v2 >= v0 - FACE_BAND else -1)


@njit(cache=True)
def _world_rows(p1, J1, p2, J2, pairs, radii, pieces, clearance, K, lb, ub, screen, candidates, n_candidates, G, h,
                scale, ids, start, id_offset):
    """Eq. (7)'s rows for the candidate pairs (``_world_candidates``): a pair at distance d (module docstring)
    whose points move with J (static: J_k, one arm's two points: J_k - J_m) keeps d/dt d >= -K (d - clearance),
    i.e. -u^T J qdot <= K (d - clearance), written unit-norm from row ``start``; with ``screen`` a row that no
    velocity in [lb, ub] violates is dropped (2, exact). Against a polytope, d is its nearest face's value,
    and the faces within FACE_BAND of it get the same row along their own normals (at most FACE_ROWS in
    all): the face that takes over at an edge then finds the velocity already held to its row, where a row
    appearing at once could ask more than the motors can change in one step (dynamic mode). Each only adds
    a constraint. Row ids: id_offset + FACE_ROWS * pair index + slot. Returns the rows kept."""
    n1, n = J1.shape[2], lb.shape[0]
    count = start
    for c in range(n_candidates):
        r = candidates[c]
        arm, k, m, d, u0, u1, u2 = _pair_geometry(r, p1, p2, pairs, radii, pieces)
        J = J1 if arm == 0 else J2
        offset, width = (0, n1) if arm == 0 else (n1, n - n1)
        rhs = K * (d - clearance)
        piece, f1, f2 = pairs[r, 2], -1, -1
        if m < 0 and pieces[piece, 0] == POLYTOPE:
            if arm == 0:
                f1, f2 = _near_faces(p1[k, 0], p1[k, 1], p1[k, 2], piece, pieces)
            else:
                f1, f2 = _near_faces(p2[k, 0], p2[k, 1], p2[k, 2], piece, pieces)
        for slot in range(FACE_ROWS):
            if slot == 1:
                if f1 < 0:
                    break
                u0, u1, u2 = pieces[piece, f1], pieces[piece, f1 + 1], pieces[piece, f1 + 2]
            elif slot == 2:
                if f2 < 0:
                    break
                u0, u1, u2 = pieces[piece, f2], pieces[piece, f2 + 1], pieces[piece, f2 + 2]
            reach, norm = 0.0, 0.0
            for j in range(n):
                G[count, j] = 0.0
            for j in range(width):
                g = -(u0 * J[k, 0, j] + u1 * J[k, 1, j] + u2 * J[k, 2, j])
                if m >= 0:
                    g += u0 * J[m, 0, j] + u1 * J[m, 1, j] + u2 * J[m, 2, j]
                G[count, offset + j] = g
                reach += max(g * lb[offset + j], g * ub[offset + j])
                norm += g * g
            count = _keep_row(G, h, scale, ids, count, rhs, reach, norm, screen, id_offset + FACE_ROWS * r + slot)
    return count - start


@njit(cache=True, inline="always")
def _speed_bound(k, points, origins, counts, vmax, offset):
    """Point k's bound of ``_speed_bounds``, its joints' vmax from vmax[offset] on."""
    total = 0.0
    for j in range(counts[k]):
        d0, d1, d2 = points[k, 0] - origins[j, 0], points[k, 1] - origins[j, 1], points[k, 2] - origins[j, 2]
        total += math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * vmax[offset + j]
    return total


@njit(cache=True)
def _speed_bounds(points, origins, counts, vmax, out):
    """|J_k qdot| <= sum over the joints that move point k of ||p_k - o_j|| vmax_j (unit axes)."""
    for k in range(points.shape[0]):
        out[k] = _speed_bound(k, points, origins, counts, vmax, 0)
