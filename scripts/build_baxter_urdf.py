"""Build dualarm_env/assets/baxter.urdf, a fast-loading Baxter, from the official Rethink URDF.

Why: the official ``baxter_description`` URDF (shipped in the optional ``example-robot-data``
package) takes 1-3 s to load in PyBullet because of its DAE meshes, and carries head, sonar,
camera, range-sensor and gripper-finger links that dualarm never uses.

What: this script keeps, verbatim, the joints (origins, axes, limits) and link inertials of the
base, torso, pedestal, arm mounts and both 7-DoF arms down to the gripper endpoint frame
(``*_hand_link``, ``*_gripper_base_link``, ``*_gripper``), with the official link names. The arms'
geometry becomes primitives: the official arm collision cylinders (the ``*_visual`` links'
cylinders are moved onto the link they surround). The torso and pedestal keep the shape of their
official collision meshes, which are concave (the torso's convex hull spans the shoulder housings,
PyBullet would collide it whole): each is cut into a few convex pieces by CoACD (approximate convex
decomposition, ``coacd`` on PyPI; ``DECOMPOSITION`` holds its settings), and each piece is replaced by a
polytope of at most ``MAX_FACES`` faces that contains it (``outer_polytope``), written as a small OBJ
under ``assets/baxter/`` and used for both collision and visual: the runtime needs neither coacd nor the
official meshes. The script prints, per link, how far the pieces reach outside the mesh's solid and
how much of that solid they cover (``coverage``). A ``world`` root link is added at the floor; ``base``
stands above it at the pedestal height, measured as the lowest vertex of the official pedestal
collision mesh. PyBullet link frames match the official model exactly.

Usage: python scripts/build_baxter_urdf.py [OUTPUT]   (requires example-robot-data and coacd:
       pip install "dualarm[meshes]"; a few minutes, CoACD's torso run dominates)
"""

from __future__ import annotations

import copy
import importlib.metadata
import pathlib
import sys
import xml.etree.ElementTree as ET

import numpy as np

OUTPUT = pathlib.Path(__file__).resolve().parents[1] / "dualarm_env" / "assets" / "baxter.urdf"
OFFICIAL = "robots/baxter_description/urdf/baxter.urdf"  # inside example-robot-data's share dir

ARM_LINKS = ["arm_mount", "upper_shoulder", "lower_shoulder", "upper_elbow", "lower_elbow",
             "upper_forearm", "lower_forearm", "wrist", "hand_link", "gripper_base_link", "gripper"]
# Output order = PyBullet link order: the left arm (the paper's arm 1) comes first.
LINKS = ["base", "torso", "pedestal"] + [f"{s}_{n}" for s in ("left", "right") for n in ARM_LINKS]

# Fixed links whose collision cylinder lies on an arm joint's axis, so it sits identically on the
# joint's child link: the "*_visual" twins of the upper elbow and upper forearm.
TWINS = {"upper_elbow": "upper_elbow_visual", "upper_forearm": "upper_forearm_visual"}

# The fixed links whose official collision mesh is decomposed, and CoACD's settings for each:
# ``threshold`` is CoACD's concavity bound (a fraction of the mesh's bounding-box diagonal: torso 1.23 m,
# pedestal 1.32 m), ``max_convex_hull`` caps the piece count (CoACD merges pieces to meet it).
DECOMPOSITION = {
    "torso": {"threshold": 0.1, "max_convex_hull": 8},
    "pedestal": {"threshold": 0.05, "max_convex_hull": 6},
}
MAX_FACES = 16  # faces of each piece's polytope: every arm sphere is checked against every face
FACE_TOLERANCE = 0.005  # m: a polytope stops growing faces once no vertex is farther outside its piece
PIECES = OUTPUT.parent / "baxter"  # the pieces' OBJ files, named <link>_<i>.obj, referenced relatively
COVERAGE_PITCH = 0.004  # m: the voxel size of the mesh's solid in ``coverage``
# Visual colours, official where the official file has one; arm links default to "darkred".
MATERIALS = {"darkred": ".5 .1 .1 1", "darkgray": ".2 .2 .2 1", "black": ".1 .1 .1 1",
             "gray": ".6 .6 .6 1"}
COLORS = {"pedestal": "darkgray", "torso": "darkgray", "wrist": "black", "hand_link": "black",
          "gripper_base_link": "gray"}


def find_official_urdf() -> pathlib.Path:
    """The official Baxter URDF inside the installed example-robot-data distribution."""
    for f in importlib.metadata.files("example-robot-data") or []:
        if f.as_posix().endswith(OFFICIAL):
            return pathlib.Path(f.locate()).resolve()
    raise FileNotFoundError(f"{OFFICIAL} not found in example-robot-data")


def pose(origin: ET.Element | None) -> tuple[list[float], list[float]]:
    """(xyz, rpy) of a URDF <origin>; zeros where absent."""
    attributes = {} if origin is None else origin.attrib
    xyz, rpy = ([float(v) for v in attributes.get(key, "0 0 0").split()] for key in ("xyz", "rpy"))
    return xyz, rpy


def transform(origin: ET.Element | None) -> np.ndarray:
    """4x4 homogeneous transform of a URDF <origin> (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    xyz, rpy = pose(origin)
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy), np.sin(rpy)
    t = np.eye(4)
    t[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    t[:3, 3] = xyz
    return t


def mesh_vertices(path: pathlib.Path) -> np.ndarray:
    """Vertex positions (n, 3) of a COLLADA file whose scene nodes carry no transform."""
    root = ET.parse(path).getroot()
    scale = float(next(e for e in root.iter() if e.tag.endswith("unit")).get("meter", 1))
    arrays = [e for e in root.iter() if e.tag.endswith("float_array") and "positions" in e.get("id")]
    return scale * np.concatenate([np.array(a.text.split(), float) for a in arrays]).reshape(-1, 3)


def pedestal_height(robot: ET.Element, share: pathlib.Path) -> float:
    """Height of `base` above the floor: minus the lowest z of the pedestal collision mesh."""
    joints = {j.find("child").get("link"): j for j in robot.findall("joint")}
    t, link = np.eye(4), "pedestal"
    while link != "base":  # pose of the pedestal link in the base frame
        t, link = transform(joints[link].find("origin")) @ t, joints[link].find("parent").get("link")
    collision = robot.find("link[@name='pedestal']/collision")
    t = t @ transform(collision.find("origin"))
    mesh = collision.find("geometry/mesh").get("filename").removeprefix("package://")
    vertices = mesh_vertices(share / mesh)
    return -float((vertices @ t[:3, :3].T + t[:3, 3])[:, 2].min())


def collision_mesh(robot: ET.Element, share: pathlib.Path, name: str):
    """The official collision mesh of link `name` in the link's frame (trimesh, vertices merged)."""
    import trimesh

    collision = robot.find(f"link[@name='{name}']/collision")
    path = share / collision.find("geometry/mesh").get("filename").removeprefix("package://")
    mesh = trimesh.load(path, force="mesh")
    mesh.merge_vertices()
    mesh.apply_transform(transform(collision.find("origin")))
    return mesh


def outer_polytope(vertices: np.ndarray) -> np.ndarray:
    """The vertices of a polytope of at most MAX_FACES faces that contains the convex hull of `vertices`:
    the six planes of the hull's principal-axis bounding box, then, one at a time, the hull facet plane
    that cuts off the vertex farthest outside the hull, until no vertex is more than FACE_TOLERANCE
    outside (or MAX_FACES is reached). Every plane is a supporting plane of the hull: the polytope
    contains it, whatever the face budget."""
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    hull = ConvexHull(vertices)
    facets = hull.equations  # n . x + d <= 0 inside
    points = vertices[hull.vertices]
    centre = points.mean(axis=0)
    axes = np.linalg.svd(points - centre, full_matrices=False)[2]
    planes = np.array([np.r_[n, -(points @ n).max()] for a in axes for n in (a, -a)])
    while True:
        corners = HalfspaceIntersection(planes, centre).intersections
        excess = corners @ facets[:, :3].T + facets[:, 3]
        worst = excess.max(axis=1)
        if worst.max() <= FACE_TOLERANCE or len(planes) >= MAX_FACES:
            return corners
        planes = np.vstack([planes, facets[np.argmax(excess[np.argmax(worst)])]])


def decompose(mesh, threshold: float, max_convex_hull: int) -> list[np.ndarray]:
    """Convex pieces of `mesh` (each as its outer polytope's vertices), by CoACD (seeded: repeatable)."""
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), threshold=threshold,
                            max_convex_hull=max_convex_hull, seed=0)
    return [outer_polytope(np.asarray(vertices)) for vertices, _ in parts]


def coverage(mesh, pieces: list[np.ndarray]) -> dict:
    """How well the union of `pieces` fits `mesh`'s solid (the mesh voxelized at COVERAGE_PITCH and filled:
    the official meshes are not watertight): the farthest that points sampled on the pieces' surfaces
    (and their vertices) lie outside it, per piece (m; a point in a solid voxel counts as inside, one
    outside as its distance to the mesh's surface, from 300,000 samples), and the fraction of its
    voxels whose centre lies within half a voxel's diagonal of some piece."""
    import trimesh
    from scipy.spatial import ConvexHull, cKDTree

    solid = mesh.voxelized(COVERAGE_PITCH).fill()
    surface = cKDTree(trimesh.sample.sample_surface(mesh, 300_000, seed=0)[0])

    def inside(points):
        index = np.round((points - solid.transform[:3, 3]) / COVERAGE_PITCH).astype(int)
        ok = np.all((index >= 0) & (index < solid.matrix.shape), axis=1)
        out = np.zeros(len(points), bool)
        out[ok] = solid.matrix[tuple(index[ok].T)]
        return out

    outside, covered = [], np.zeros(len(solid.points), bool)
    for k, corners in enumerate(pieces):
        hull = trimesh.convex.convex_hull(corners)
        samples = np.vstack([corners, trimesh.sample.sample_surface(hull, 20_000, seed=k)[0]])
        distance = surface.query(samples)[0]
        distance[inside(samples)] = 0.0
        outside.append(float(distance.max()))
        equations = ConvexHull(corners).equations
        reach = (solid.points @ equations[:, :3].T + equations[:, 3]).max(axis=1)
        covered |= reach <= COVERAGE_PITCH * np.sqrt(3) / 2
    return {"outside_m": outside, "covered": float(covered.mean()),
            "solid_m3": float(solid.filled_count * COVERAGE_PITCH ** 3),
            "pieces_m3": float(sum(ConvexHull(c).volume for c in pieces))}


def write_obj(path: pathlib.Path, corners: np.ndarray) -> None:
    """A convex polytope as an OBJ: its vertices and its hull's triangles, outward."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(corners)
    used = np.unique(hull.simplices)
    number = {int(v): i + 1 for i, v in enumerate(used)}
    lines = [f"# {path.stem}: a convex piece of the official collision mesh (scripts/build_baxter_urdf.py)"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in corners[used].tolist()]  # exact: coplanar stays coplanar
    centre = corners[used].mean(axis=0)
    for triangle in hull.simplices:
        a, b, c = corners[triangle]
        if np.cross(b - a, c - a) @ (a - centre) < 0:
            triangle = triangle[[0, 2, 1]]
        lines.append("f " + " ".join(str(number[int(v)]) for v in triangle))
    path.write_text("\n".join(lines) + "\n")


def arm_cylinders(robot: ET.Element, name: str) -> list[tuple]:
    """The official collision cylinders of arm link `name` (and of its twin, see TWINS)."""
    def cylinders(link: str) -> list[tuple[ET.Element, ET.Element]]:
        return [(c.find("origin"), c.find("geometry/cylinder"))
                for c in robot.findall(f"link[@name='{link}']/collision")]

    shapes = [(*pose(origin), "cylinder", (float(c.get("radius")), float(c.get("length"))))
              for origin, c in cylinders(name)]
    side, _, short = name.partition("_")
    if short in TWINS:
        origins = {j.find("child").get("link"): j.find("origin") for j in robot.findall("joint")}
        twin = f"{side}_{TWINS[short]}"
        offset = np.linalg.inv(transform(origins[name])) @ transform(origins[twin])
        for origin, c in cylinders(twin):
            t = offset @ transform(origin)
            assert np.allclose(t[:3, :3], np.eye(3)) and np.allclose(t[:2, 3], 0), twin
            shapes.append((t[:3, 3].round(12) + 0.0, (0, 0, 0), "cylinder",
                           (float(c.get("radius")), float(c.get("length")))))
    return shapes


def shape_elements(xyz, rpy, shape: str, size, material: str) -> tuple[ET.Element, ET.Element]:
    """<visual> and <collision> holding one shape; size: box extents, (radius, length) or a mesh's file."""
    def numbers(values):
        return " ".join(f"{v:.12g}" for v in values)

    elements = ET.Element("visual"), ET.Element("collision")
    for element in elements:
        ET.SubElement(element, "origin", xyz=numbers(xyz), rpy=numbers(rpy))
        geometry = ET.SubElement(element, "geometry")
        if shape == "box":
            ET.SubElement(geometry, "box", size=numbers(size))
        elif shape == "mesh":
            ET.SubElement(geometry, "mesh", filename=size)
        else:
            ET.SubElement(geometry, shape, radius=f"{size[0]:.12g}", length=f"{size[1]:.12g}")
    color = ET.SubElement(elements[0], "material", name=material)
    ET.SubElement(color, "color", rgba=MATERIALS[material])
    return elements


def body_shapes(source: ET.Element, share: pathlib.Path, folder: pathlib.Path, relative: str) -> dict:
    """Per decomposed link, its pieces written to `folder` as OBJs, as shapes (named `relative`/file)."""
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.glob("*.obj"):
        old.unlink()
    shapes = {}
    for name, settings in DECOMPOSITION.items():
        mesh = collision_mesh(source, share, name)
        pieces = decompose(mesh, **settings)
        measured = coverage(mesh, pieces)
        faces = []
        for k, corners in enumerate(pieces):
            write_obj(folder / f"{name}_{k}.obj", corners)
            faces.append(len(corners))
        print(f"{name}: {len(pieces)} pieces (CoACD {settings}), at most {MAX_FACES} faces each; outside the "
              f"mesh's solid by at most {100 * max(measured['outside_m']):.1f} cm (per piece: "
              f"{', '.join(f'{100 * d:.1f}' for d in measured['outside_m'])}); {100 * measured['covered']:.1f}% of "
              f"the solid covered; volume {measured['pieces_m3']:.4f} m^3 (solid {measured['solid_m3']:.4f})")
        shapes[name] = [((0, 0, 0), (0, 0, 0), "mesh", f"{relative}/{name}_{k}.obj") for k in range(len(pieces))]
    return shapes


def build(official: pathlib.Path, output: pathlib.Path = OUTPUT) -> ET.Element:
    source = ET.parse(official).getroot()
    share = official.parents[len(pathlib.PurePath(OFFICIAL).parts)]
    height = pedestal_height(source, share)
    shapes = body_shapes(source, share, output.parent / PIECES.name, PIECES.name)
    # PyBullet gives links without <inertial> 1 kg and prints a warning; give `world` and `base`
    # the 0.1 g inertial the official file uses for its other frames (they are welded anyway).
    frame_inertial = source.find("link[@name='left_arm_mount']/inertial")

    robot = ET.Element("robot", name="baxter")
    robot.append(ET.Comment(f" Generated by scripts/build_baxter_urdf.py from example-robot-data "
                            f"{importlib.metadata.version('example-robot-data')} {OFFICIAL} "))
    ET.SubElement(robot, "link", name="world").append(copy.deepcopy(frame_inertial))
    joint = ET.SubElement(robot, "joint", name="world_to_base", type="fixed")
    ET.SubElement(joint, "origin", xyz=f"0 0 {height:.9g}", rpy="0 0 0")
    ET.SubElement(joint, "parent", link="world")
    ET.SubElement(joint, "child", link="base")

    joints = {j.find("child").get("link"): j for j in source.findall("joint")}
    for name in LINKS:
        official_link = source.find(f"link[@name='{name}']")
        link = ET.SubElement(robot, "link", name=name)
        short = name.removeprefix("left_").removeprefix("right_")
        for shape in shapes.get(name) or arm_cylinders(source, name):
            link.extend(shape_elements(*shape, COLORS.get(short, "darkred")))
        inertial = official_link.find("inertial")
        link.append(copy.deepcopy(frame_inertial if inertial is None else inertial))
        if name in joints:
            robot.append(copy.deepcopy(joints[name]))
    ET.indent(robot)
    return robot


def main() -> None:
    output = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else OUTPUT
    output.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(build(find_official_urdf(), output)).write(output, encoding="utf-8", xml_declaration=True)
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
