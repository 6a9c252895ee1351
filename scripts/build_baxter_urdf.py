"""Build dualarm_env/assets/baxter.urdf, a fast-loading Baxter, from the official Rethink URDF.

Why: the official ``baxter_description`` URDF (shipped in the optional ``example-robot-data``
package) takes 1-3 s to load in PyBullet because of its DAE meshes, and carries head, sonar,
camera, range-sensor and gripper-finger links that dualarm never uses.

What: this script keeps, verbatim, the joints (origins, axes, limits) and link inertials of the
base, torso, pedestal, arm mounts and both 7-DoF arms down to the gripper endpoint frame
(``*_hand_link``, ``*_gripper_base_link``, ``*_gripper``), with the official link names. All
geometry becomes primitives: the official arm collision cylinders (the ``*_visual`` links'
cylinders are moved onto the link they surround) and boxes/cylinders for torso and pedestal,
each used for both collision and visual. A ``world`` root link is added at the floor; ``base``
stands above it at the pedestal height, measured as the lowest vertex of the official pedestal
collision mesh. PyBullet link frames match the official model exactly.

Usage: python scripts/build_baxter_urdf.py [OUTPUT]   (requires example-robot-data)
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

# Stand-ins for the mesh collisions: (xyz, rpy, shape, size), sizes from the official mesh bounds.
# Pedestal: foot x [-0.502, 0.417], y +-0.416, z [-0.924, -0.647]; column r 0.162 up to -0.062.
# Torso: x [-0.218, 0.2], z [-0.062, 0.6]; y narrowed to +-0.19 (mesh: +-0.336 including the
# shoulder housings) so the box clears the upper-shoulder cylinders (r 0.06 at y = +-0.259).
BODY_SHAPES = {
    "pedestal": [((-0.04245, 0, -0.78539), (0, 0, 0), "box", (0.919, 0.8313, 0.2776)),
                 ((0, 0, -0.35406), (0, 0, 0), "cylinder", (0.1622, 0.58508))],
    "torso": [((-0.009, 0, 0.26925), (0, 0, 0), "box", (0.418, 0.38, 0.6615))],
}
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
    """<visual> and <collision> holding one primitive; size: box extents or (radius, length)."""
    def numbers(values):
        return " ".join(f"{v:.12g}" for v in values)

    elements = ET.Element("visual"), ET.Element("collision")
    for element in elements:
        ET.SubElement(element, "origin", xyz=numbers(xyz), rpy=numbers(rpy))
        geometry = ET.SubElement(element, "geometry")
        if shape == "box":
            ET.SubElement(geometry, "box", size=numbers(size))
        else:
            ET.SubElement(geometry, shape, radius=f"{size[0]:.12g}", length=f"{size[1]:.12g}")
    color = ET.SubElement(elements[0], "material", name=material)
    ET.SubElement(color, "color", rgba=MATERIALS[material])
    return elements


def build(official: pathlib.Path) -> ET.Element:
    source = ET.parse(official).getroot()
    share = official.parents[len(pathlib.PurePath(OFFICIAL).parts)]
    height = pedestal_height(source, share)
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
        for shape in BODY_SHAPES.get(name) or arm_cylinders(source, name):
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
    ET.ElementTree(build(find_official_urdf())).write(output, encoding="utf-8", xml_declaration=True)
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
