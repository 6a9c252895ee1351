"""Write dualarm_env/assets/modular.urdf: the paper's planar 8-DoF modular robot (its Fig. 3).

The paper's DH table is not in its text, so the geometry is our reading (see README, "Robot models"):
two planar 4-joint arms in the world x-z plane (the paper's [x; y]), joint axes along -y so that angles
are counter-clockwise positive seen from -y, theta1 measured from +x, link lengths 0.225/0.15/0.125/0.10 m,
arm 1 based at (+0.17, 0.585), arm 2 at (-0.17, 0.585). Links are capsules of radius 0.02 m.

Run: python scripts/build_modular_urdf.py
"""

from pathlib import Path

LINK_LENGTHS = (0.225, 0.15, 0.125, 0.10)
LINK_MASSES = (1.0, 0.8, 0.6, 0.4)
LINK_RADIUS = 0.02
BASES = {"arm1": 0.17, "arm2": -0.17}
BASE_HEIGHT = 0.585
LIMIT_RAD, VELOCITY_RAD_S, EFFORT_NM = 2.0, 2.0, 50.0
COLORS = {"arm1": "0.85 0.35 0.2 1", "arm2": "0.2 0.45 0.85 1"}


def inertial(mass, length):
    """Solid rod along x of the given mass and length, centred on its midpoint."""
    i_long = mass * LINK_RADIUS**2 / 2
    i_perp = mass * (3 * LINK_RADIUS**2 + length**2) / 12
    return (
        f'<inertial><origin xyz="{length / 2} 0 0"/><mass value="{mass}"/>'
        f'<inertia ixx="{i_long:.6g}" iyy="{i_perp:.6g}" izz="{i_perp:.6g}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>"
    )


def capsule_link(name, length, mass, color):
    shape = f'<geometry><capsule radius="{LINK_RADIUS}" length="{length}"/></geometry>'
    origin = f'<origin xyz="{length / 2} 0 0" rpy="0 1.5707963267948966 0"/>'
    return (
        f'  <link name="{name}">{inertial(mass, length)}\n'
        f'    <visual>{origin}{shape}<material name="{name}_mat"><color rgba="{color}"/></material></visual>\n'
        f"    <collision>{origin}{shape}</collision>\n  </link>\n"
    )


def joint(name, kind, parent, child, xyz, limits=True):
    text = f'  <joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
    text += f'<origin xyz="{xyz[0]} {xyz[1]} {xyz[2]}" rpy="0 0 0"/>'
    if limits:
        text += (
            '<axis xyz="0 -1 0"/>'
            f'<limit lower="{-LIMIT_RAD}" upper="{LIMIT_RAD}" velocity="{VELOCITY_RAD_S}" effort="{EFFORT_NM}"/>'
        )
    return text + "</joint>\n"


def point_link(name, visual=""):
    tiny = '<inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>'
    return f'  <link name="{name}">{tiny}{visual}</link>\n'


def build():
    base_box = (
        '<visual><origin xyz="0 0 0.29"/><geometry><box size="0.5 0.06 0.58"/></geometry>'
        '<material name="grey"><color rgba="0.6 0.6 0.6 1"/></material></visual>'
    )
    parts = ['<?xml version="1.0"?>\n<robot name="dualarm_modular">\n', point_link("world", base_box)]
    for arm, x in BASES.items():
        parts.append(point_link(f"{arm}_base"))
        parts.append(joint(f"{arm}_mount", "fixed", "world", f"{arm}_base", (x, 0, BASE_HEIGHT), limits=False))
        parent, offset = f"{arm}_base", 0.0
        for i, (length, mass) in enumerate(zip(LINK_LENGTHS, LINK_MASSES), start=1):
            child = f"{arm}_link{i}"
            parts.append(capsule_link(child, length, mass, COLORS[arm]))
            parts.append(joint(f"{arm}_joint{i}", "revolute", parent, child, (offset, 0, 0)))
            parent, offset = child, length
        parts.append(point_link(f"{arm}_ee"))
        parts.append(joint(f"{arm}_ee_fixed", "fixed", parent, f"{arm}_ee", (offset, 0, 0), limits=False))
    parts.append("</robot>\n")
    return "".join(parts)


if __name__ == "__main__":
    out = Path(__file__).resolve().parents[1] / "dualarm_env" / "assets" / "modular.urdf"
    out.write_text(build())
    print(f"wrote {out}")
