"""Spheres that contain every collision shape of each arm, derived from the URDF (not placed by hand).

For each link of an arm with collision geometry (a link fixed to a chain link counts as part of it, and so
does one behind a joint that is not an arm joint, such as a gripper's finger: the simulator holds those
joints at zero), every shape is covered by spheres, each shape by its own rule:
- a cylinder of radius r and length l: n spheres centred along its axis at spacing s = l / n, of radius
  sqrt(r^2 + (s/2)^2) (a point at axial offset <= s/2 from a centre and radial distance <= r is within
  it); a capsule like the cylinder of length l + 2r that contains it; a sphere by itself;
- a box or a mesh: PyBullet collides a mesh as the convex hull of its vertices (or, for a compound mesh,
  each part's hull, all inside the hull of all vertices), so the hull of its vertices (a box's 8 corners)
  is cut by planes across its principal axis into n slabs; each slab's piece of the hull is a convex
  polytope whose vertices are the hull's vertices inside the slab and the points where the hull's edges
  cross the slab's planes, and the sphere that contains those vertices contains the piece.
n is the fewest slabs whose spacing s keeps sqrt(r^2 + (s/2)^2) at most R = max(the robot's envelope
radius, hypot(r, cover_spacing r / 2)), r the shape's largest distance from its axis:
``RobotSpec.cover_spacing`` trades sphere count against slack (how far a sphere reaches beyond the shape).
Every point of every shape is then inside some sphere of its arm, so two arms whose spheres are all apart
cannot touch. A shape that cannot be covered (an unknown geometry, a mesh file that is missing or
unreadable) raises a ValueError naming the link and the shape.

``ContactGate`` uses this to ask PyBullet for contacts only when contact is possible (the check stays
exact).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from numba import njit

from dualarm_env.kinematics import DualArmKinematics, KeyPoint, _rpy_matrix

MARGIN = 0.01  # m added to every radius: PyBullet's collision margins and single-precision link poses
GEOMETRIES = ("sphere", "box", "capsule", "cylinder", "mesh")


def _origin(node):
    origin = node.find("origin") if node is not None else None
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()] if origin is not None else [0.0, 0.0, 0.0]
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()] if origin is not None else [0.0, 0.0, 0.0]
    return _rpy_matrix(rpy), np.array(xyz)


def _slab_count(length: float, r: float, target_radius: float, spacing: float) -> int:
    """The fewest slabs of a shape of axial length ``length`` and radial extent r (the rule above)."""
    R = max(target_radius, r * math.hypot(1.0, spacing / 2))
    return max(1, math.ceil(length / (2 * math.sqrt(R * R - r * r))))


def _cylinder_spheres(r: float, length: float, target_radius: float, spacing: float):
    n = _slab_count(length, r, target_radius, spacing)
    s = length / n
    return [(np.array([0.0, 0.0, -length / 2 + s / 2 + i * s]), math.hypot(r, s / 2)) for i in range(n)]


def _enclosing_centre(points: np.ndarray, iterations: int = 200) -> np.ndarray:
    """A centre close to that of the smallest ball around ``points`` (Badoiu-Clarkson); the radius is
    then measured exactly, so only the slack, never the cover, depends on how close it is."""
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    for i in range(1, iterations + 1):
        far = points[np.argmax(np.einsum("ij,ij->i", points - centre, points - centre))]
        centre = centre + (far - centre) / (i + 1)
    return centre


def hull_spheres(vertices, target_radius: float, spacing: float = 1.0):
    """Spheres (centre, radius) that contain the convex hull of ``vertices`` (k, 3): slabs across its
    principal axis, one sphere per slab around that slab's piece of the hull (module docstring)."""
    from scipy.spatial import ConvexHull, QhullError

    vertices = np.unique(np.asarray(vertices, dtype=float).reshape(-1, 3), axis=0)
    try:
        hull = ConvexHull(vertices)
        corners, triangles = hull.vertices, hull.simplices
    except QhullError:  # flat or degenerate (a plate, a segment, a point)
        if len(vertices) > 300:  # joggled: the same points, facets of a hull a hair thick
            hull = ConvexHull(vertices, qhull_options="QJ")
            corners, triangles = hull.vertices, hull.simplices
        else:  # every pair of points: a superset of the hull's edges, each inside the hull
            corners = np.arange(len(vertices))
            triangles = np.array([(i, j, j) for i in corners for j in corners if i < j] or [(0, 0, 0)])
    edges = np.unique(np.sort(np.vstack([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [0, 2]]]),
                              axis=1), axis=0)
    points = vertices[corners]
    mean = points.mean(axis=0)
    axis = np.linalg.svd(points - mean, full_matrices=False)[2][0]
    t = (vertices - mean) @ axis  # every input point's axial coordinate (edges index the input)
    radial = np.linalg.norm(points - mean - np.outer(t[corners], axis), axis=1).max()
    low, high = t[corners].min(), t[corners].max()
    n = _slab_count(high - low, radial, target_radius, spacing)
    planes = low + (high - low) * np.arange(n + 1) / n
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    cuts = []  # where the hull's edges cross each plane
    for plane in planes:
        crossing = (np.minimum(ta, tb) <= plane) & (np.maximum(ta, tb) >= plane) & (ta != tb)
        w = ((plane - ta[crossing]) / (tb[crossing] - ta[crossing]))[:, None]
        cuts.append(a[crossing] + w * (b[crossing] - a[crossing]))
    spheres = []
    for i in range(n):
        inside = points[(t[corners] >= planes[i]) & (t[corners] <= planes[i + 1])]
        piece = np.vstack([inside, cuts[i], cuts[i + 1]])
        centre = _enclosing_centre(piece)
        spheres.append((centre, float(np.sqrt(np.einsum("ij,ij->i", piece - centre, piece - centre).max()))))
    return spheres


def _mesh_path(filename, urdf: Path) -> Path:
    """The file of a URDF mesh ``filename`` (absolute, ``file://``, ``package://`` or relative to the URDF or a
    folder above it)."""
    if not filename:
        raise ValueError("the mesh has no filename")
    relative = filename.removeprefix("file://").removeprefix("package://")
    candidates = [Path(relative)] if Path(relative).is_absolute() else [
        folder / relative for folder in (urdf.parent, *urdf.parent.parents)]
    path = next((c for c in candidates if c.is_file()), None)
    if path is None:
        raise ValueError(f"mesh file {filename!r} not found (looked beside {urdf})")
    return path


def _mesh_vertices(mesh, urdf: Path) -> np.ndarray:
    """The vertices of a URDF ``<mesh>`` (file frame, scaled), read with trimesh."""
    import trimesh

    path = _mesh_path(mesh.get("filename"), urdf)
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many kinds for files it cannot read
        raise ValueError(f"mesh file {str(path)!r} could not be read ({error})") from error
    vertices = np.asarray(getattr(loaded, "vertices", ()), dtype=float).reshape(-1, 3)
    if len(vertices) < 1 or not np.all(np.isfinite(vertices)):
        raise ValueError(f"mesh file {str(path)!r} holds no finite vertices")
    scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
    return vertices * np.array(scale if len(scale) == 3 else scale * 3)


def _shape_spheres(geometry, urdf: Path, target_radius: float, spacing: float):
    """Spheres (centre in the shape frame, radius) covering one URDF geometry."""
    shape = geometry[0] if geometry is not None and len(geometry) else None
    if shape is None or shape.tag not in GEOMETRIES:
        raise ValueError(f"geometry must be one of {GEOMETRIES}, got {None if shape is None else shape.tag!r}")
    if shape.tag in ("capsule", "cylinder"):
        r, length = float(shape.get("radius")), float(shape.get("length"))
        return _cylinder_spheres(r, length + 2 * r if shape.tag == "capsule" else length, target_radius, spacing)
    if shape.tag == "sphere":
        return [(np.zeros(3), float(shape.get("radius")))]
    if shape.tag == "box":
        half = np.array([float(v) for v in shape.get("size").split()]) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        return hull_spheres(corners, target_radius, spacing)
    return hull_spheres(_mesh_vertices(shape, urdf), target_radius, spacing)


def collision_spheres(robot, with_links: bool = False):
    """Per arm: KeyPoints (sphere centres on chain links) and radii covering every collision shape of the
    arm's links (and, ``with_links``, the name of the URDF link each sphere covers a shape of). Raises
    ValueError naming the link and the shape that cannot be covered."""
    urdf = Path(robot.urdf)
    root = ET.parse(urdf).getroot()
    joints = {j.find("child").get("link"): j for j in root.findall("joint")}
    links = {link.get("name"): link for link in root.findall("link")}
    arm_joints = {name for arm in robot.arm_joints for name in arm}
    out = []
    for arm in range(2):
        chain, link = [], robot.ee_links[arm]
        while link in joints:
            chain.append(link)
            link = joints[link].find("parent").get("link")
        first = next(j.find("child").get("link") for j in joints.values() if j.get("name") == robot.arm_joints[arm][0])
        chain = set(chain[: chain.index(first) + 1])  # the arm's moving links
        points, radii, owners = [], [], []
        for name, node in links.items():
            # walk up to the chain link carrying this one (its frame: R, t) through joints that are not
            # arm joints: fixed ones, and others (a gripper's fingers) that the simulator holds at zero
            R, t, carrier = np.eye(3), np.zeros(3), name
            while carrier not in chain and carrier in joints and joints[carrier].get("name") not in arm_joints:
                Rj, tj = _origin(joints[carrier])
                R, t = Rj @ R, Rj @ t + tj
                carrier = joints[carrier].find("parent").get("link")
            if carrier not in chain:
                continue  # not on this arm (the torso, the pedestal, the other arm)
            for index, collision in enumerate(node.findall("collision")):
                try:
                    spheres = _shape_spheres(collision.find("geometry"), urdf, robot.envelope_radius,
                                             robot.cover_spacing)
                except (ValueError, TypeError) as error:
                    raise ValueError(f"robot {robot.name!r}: collision shape {index} of link {name!r} cannot be "
                                     f"covered by spheres: {error}") from error
                Rs, ts = _origin(collision)
                for centre, radius in spheres:
                    points.append(KeyPoint(carrier, tuple(R @ (Rs @ centre + ts) + t)))
                    radii.append(radius)
                    owners.append(name)
        out.append((tuple(points), np.array(radii), tuple(owners)) if with_links else (tuple(points), np.array(radii)))
    return out


@njit(cache=True)
def _apart(p1, r1, p2, r2, margin):
    """True if every sphere of arm 1 is more than ``margin`` away from every sphere of arm 2."""
    for k in range(r1.shape[0]):
        for m in range(r2.shape[0]):
            d = (p1[k + 1, 0] - p2[m + 1, 0]) ** 2 + (p1[k + 1, 1] - p2[m + 1, 1]) ** 2 + (p1[k + 1, 2] - p2[m + 1, 2]) ** 2
            reach = r1[k] + r2[m] + margin
            if d <= reach * reach:
                return False
    return True


class ContactGate:
    """``possible(q)``: False only when the arms' covering spheres are all apart (no contact can exist)."""

    def __init__(self, robot, margin: float = MARGIN):
        (points1, self.r1), (points2, self.r2) = robot.covering_spheres
        self.margin = margin
        self.kinematics = DualArmKinematics(robot.urdf, robot.arm_joints, robot.ee_links, (points1, points2))

    def possible(self, q) -> bool:
        n1 = self.kinematics.dofs[0]
        arm1, arm2 = self.kinematics.arms
        return self.overlap(arm1.positions(q[:n1]), arm2.positions(q[n1:]))

    def overlap(self, p1, p2) -> bool:
        """``possible`` from the spheres' centres already evaluated: rows 1.. of p1 and p2 (row 0 unused)."""
        return not _apart(p1, self.r1, p2, self.r2, self.margin)
