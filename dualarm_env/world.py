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
monitor's contact gate (safety.py) read the same distances (``_world_distances``).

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
    best, f_best = -np.inf, 9
    for f in range(9, 9 + 4 * int(pieces[i, 8]), 4):
        value = pieces[i, f] * x0 + pieces[i, f + 1] * x1 + pieces[i, f + 2] * x2 - pieces[i, f + 3]
        if value > best:
            best, f_best = value, f
    return best, pieces[i, f_best], pieces[i, f_best + 1], pieces[i, f_best + 2]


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


@njit(cache=True)
def _world_candidates(p1, o1, f1, p2, o2, f2, pairs, radii, pieces, clearance, K, lb, ub, screen, vmax, s1, s2,
                      candidates):
    """The world's pairs whose row a velocity in [lb, ub] might violate, by the certified pre-screen (1): a pair
    whose points' speed bounds (s_k, + s_m for a pair of one arm's points) cannot close K (d - clearance) is
    dropped. No Jacobian is needed. Writes their indices to ``candidates``; returns how many (every pair
    unscreened)."""
    n1 = o1.shape[0]
    for j in range(lb.shape[0]):
        vmax[j] = max(abs(lb[j]), abs(ub[j]))
    _speed_bounds(p1, o1, f1, vmax[:n1], s1)
    _speed_bounds(p2, o2, f2, vmax[n1:], s2)
    count = 0
    for r in range(pairs.shape[0]):
        arm, k, m, d, _, _, _ = _pair_geometry(r, p1, p2, pairs, radii, pieces)
        if arm == 0:
            speed = s1[k] + (s1[m] if m >= 0 else 0.0)
        else:
            speed = s2[k] + (s2[m] if m >= 0 else 0.0)
        if not screen or speed > K * (d - clearance):
            candidates[count] = r
            count += 1
    return count


@njit(cache=True)
def _world_rows(p1, J1, p2, J2, pairs, radii, pieces, clearance, K, lb, ub, screen, candidates, n_candidates, G, h,
                scale, ids, start, id_offset):
    """Eq. (7)'s rows for the candidate pairs (``_world_candidates``): a pair at distance d (module docstring)
    whose points move with J (static: J_k, one arm's two points: J_k - J_m) keeps d/dt d >= -K (d - clearance),
    i.e. -u^T J qdot <= K (d - clearance), written unit-norm from row ``start`` with ids id_offset + pair
    index; with ``screen`` a row that no velocity in [lb, ub] violates is dropped (2, exact). Returns the rows
    kept."""
    n1, n = J1.shape[2], lb.shape[0]
    count = start
    for c in range(n_candidates):
        r = candidates[c]
        arm, k, m, d, u0, u1, u2 = _pair_geometry(r, p1, p2, pairs, radii, pieces)
        J = J1 if arm == 0 else J2
        offset, width = (0, n1) if arm == 0 else (n1, n - n1)
        rhs = K * (d - clearance)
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
        if screen and reach <= rhs:
            continue  # (2): exact
        norm = max(math.sqrt(norm), 1e-12)
        for j in range(n):
            G[count, j] /= norm
        h[count] = rhs / norm
        scale[count] = norm
        ids[count] = id_offset + r
        count += 1
    return count - start


@njit(cache=True)
def _speed_bounds(points, origins, counts, vmax, out):
    """|J_k qdot| <= sum over the joints that move point k of ||p_k - o_j|| vmax_j (unit axes)."""
    for k in range(points.shape[0]):
        total = 0.0
        for j in range(counts[k]):
            d0, d1, d2 = points[k, 0] - origins[j, 0], points[k, 1] - origins[j, 1], points[k, 2] - origins[j, 2]
            total += math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) * vmax[j]
        out[k] = total
