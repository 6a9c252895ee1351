"""A RobotSpec is checked field by field when it is built, and against its URDF when it is registered:
every bad field raises a ValueError (TypeError for a wrong type) naming the field; a start that puts two
key points (or two covering spheres) closer than they must keep is refused naming the start and the pair;
a zero axis on a fixed joint is ignored, on an arm's revolute joint refused; joints of other types outside
the arms (a gripper's prismatic fingers) are tolerated, by the kinematics and by the env."""

import math
import warnings
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pybullet_data
import pytest

from dualarm_env import ROBOTS, RobotSpec, Scenario, get_robot, register_robot
from dualarm_env import env as env_module
from dualarm_env.kinematics import ArmChain, DualArmKinematics, KeyPoint, parse_urdf
from dualarm_env.references import DualReference, fixed_point
from dualarm_env.robots.registry import ENV_ENTRIES, ENV_ROBOTS
from dualarm_env.sim import bullet_client
from dualarm_env.sim import p as pb
from dualarm_env.validation import CAMERA_KEYS
from planners import PlannerParameters

BAD = "bad_spec"  # the name every spec under test registers as (removed after each test)


def _hold(ee0):
    return DualReference((fixed_point(ee0[0]), fixed_point(ee0[1])))


@pytest.fixture
def modular():
    yield get_robot("modular")
    for name in [name for name in ROBOTS if name.startswith(BAD)]:
        ROBOTS.pop(name)
    for env_id in [env_id for env_id, name in ENV_ROBOTS.items() if name.startswith(BAD)]:
        ENV_ROBOTS.pop(env_id)
        ENV_ENTRIES.pop(env_id, None)
        gym.registry.pop(env_id, None)


def _arm1(base, *joints):
    return (tuple(joints), base.arm_joints[1])


def _with(values, index, value):
    values = list(values)
    values[index] = value
    return tuple(values)


def _not_urdf(base, tmp_path):
    path = tmp_path / "robot.urdf"
    path.write_text("this is not xml")
    return path


# (field, bad value from (modular spec, tmp_path), exception, what the message must say)
CASES = [
    ("name", lambda b, t: "", ValueError, r"^name must be a non-empty str"),
    ("name", lambda b, t: 7, TypeError, r"^name must be a non-empty str"),
    ("urdf", lambda b, t: t / "missing.urdf", ValueError, r"^urdf must be an existing file, got .*missing\.urdf"),
    ("urdf", lambda b, t: 3.0, TypeError, r"^urdf must be a path"),
    ("urdf", _not_urdf, ValueError, r"urdf .*robot\.urdf' is not a readable URDF"),
    ("arm_joints", lambda b, t: b.arm_joints[:1], ValueError, r"^arm_joints must have length 2"),
    ("arm_joints", lambda b, t: ((), b.arm_joints[1]), ValueError, r"^arm_joints\[0\] must not be empty"),
    ("arm_joints", lambda b, t: _arm1(b, "arm1_joint1", "arm1_joint2", "arm1_joint3", 4), TypeError,
     r"^arm_joints\[0\]\[3\] must be a non-empty str, got int 4"),
    ("arm_joints", lambda b, t: _arm1(b, "arm1_joint1", "arm1_joint2", "arm1_joint3", "arm1_nojoint"), ValueError,
     r"arm_joints\[0\]\[3\] 'arm1_nojoint' is not a joint of the URDF"),
    ("arm_joints", lambda b, t: _arm1(b, "arm1_joint1", "arm1_joint2", "arm1_joint3", "arm1_ee_fixed"), ValueError,
     r"arm_joints\[0\]\[3\] 'arm1_ee_fixed' must be a revolute joint, got type 'fixed'"),
    ("arm_joints", lambda b, t: _arm1(b, "arm1_joint1", "arm1_joint3", "arm1_joint2", "arm1_joint4"), ValueError,
     r"arm_joints\[0\] must be the revolute joints of the chain to ee_links\[0\] 'arm1_ee'"),
    ("arm_joints", lambda b, t: (b.arm_joints[0], b.arm_joints[0]), ValueError,
     r"^arm_joints\[1\]\[0\] 'arm1_joint1' is arm_joints\[0\]\[0\] too"),
    ("ee_links", lambda b, t: ("arm1_ee",), ValueError, r"^ee_links must have length 2"),
    ("ee_links", lambda b, t: ("arm1_ee", "arm2_hand"), ValueError, r"ee_links\[1\] 'arm2_hand' is not a link"),
    ("ee_links", lambda b, t: ("arm1_ee", "arm2_link3"), ValueError, r"revolute joints of the chain to ee_links\[1\]"),
    ("key_points", lambda b, t: b.key_points[:1], ValueError, r"^key_points must have length 2"),
    ("key_points", lambda b, t: ((), b.key_points[1]), ValueError, r"^key_points\[0\] must not be empty"),
    ("key_points", lambda b, t: (("arm1_link2",), b.key_points[1]), TypeError,
     r"^key_points\[0\]\[0\] must be a KeyPoint, got str"),
    ("key_points", lambda b, t: ((KeyPoint("arm1_link2", (0.0, math.nan, 0.0)),), b.key_points[1]), ValueError,
     r"^key_points\[0\]\[0\]\.offset\[1\] must be finite, got nan"),
    ("key_points", lambda b, t: ((KeyPoint("arm1_link2", (0.0, 0.0)),), b.key_points[1]), ValueError,
     r"^key_points\[0\]\[0\]\.offset must have length 3"),
    ("key_points", lambda b, t: (b.key_points[0] + (KeyPoint("arm2_link2"),), b.key_points[1]), ValueError,
     r"key_points\[0\]\[7\] link 'arm2_link2' is not on the chain to ee_links\[0\] 'arm1_ee'"),
    ("key_points", lambda b, t: (b.key_points[0], (KeyPoint("arm2_nolink"),)), ValueError,
     r"key_points\[1\]\[0\] link 'arm2_nolink' is not a link of the URDF"),
    ("envelope_radius", lambda b, t: 0.0, ValueError, r"^envelope_radius must be > 0, got 0\.0"),
    ("envelope_radius", lambda b, t: "0.05", TypeError, r"^envelope_radius must be a number"),
    ("safety_distance", lambda b, t: 0.08, ValueError,
     r"^safety_distance must be >= 2 \* envelope_radius = 0\.1 .*got 0\.08"),
    ("safety_distance", lambda b, t: math.inf, ValueError, r"^safety_distance must be > 0, got inf"),
    ("task_axes", lambda b, t: (), ValueError, r"^task_axes must not be empty"),
    ("task_axes", lambda b, t: (0, 3), ValueError, r"^task_axes\[1\] must be a world axis 0, 1 or 2 .*got 3"),
    ("task_axes", lambda b, t: (0, True), ValueError, r"^task_axes\[1\] must be a world axis"),
    ("task_axes", lambda b, t: (2, 2), ValueError, r"^task_axes must be distinct world axes, got \(2, 2\)"),
    ("q_lower", lambda b, t: b.q_lower[:7], ValueError, r"^q_lower must have length 8 \(one per arm joint, 4 \+ 4\)"),
    ("q_lower", lambda b, t: _with(b.q_lower, 5, math.nan), ValueError, r"^q_lower\[5\] must be finite, got nan"),
    ("q_upper", lambda b, t: _with(b.q_upper, 3, -2.5), ValueError, r"^q_upper\[3\] must be > q_lower\[3\] = -2, got -2\.5"),
    ("q_upper", lambda b, t: _with(b.q_upper, 2, -2.0), ValueError, r"^q_upper\[2\] must be > q_lower\[2\]"),
    ("q_upper", lambda b, t: list(b.q_upper) + [2.0], ValueError, r"^q_upper must have length 8"),
    ("qdot_max", lambda b, t: _with(b.qdot_max, 7, 0.0), ValueError, r"^qdot_max\[7\] must be > 0, got 0\.0"),
    ("qdot_max", lambda b, t: 2.0, TypeError, r"^qdot_max must be a sequence"),
    ("nominal_q", lambda b, t: b.nominal_q[:7], ValueError, r"^nominal_q must have length 8"),
    ("nominal_q", lambda b, t: _with(b.nominal_q, 6, 2.5), ValueError,
     r"^nominal_q\[6\] must be in \[q_lower\[6\], q_upper\[6\]\] = \[-2, 2\], got 2\.5"),
    ("random_spread", lambda b, t: -0.1, ValueError, r"^random_spread must be >= 0, got -0\.1"),
    ("workspace", lambda b, t: ((-1.0, -0.1, 0.0), (1.0, -0.2, 1.5)), ValueError,
     r"^workspace\[1\]\[1\] must be > workspace\[0\]\[1\] = -0\.1, got -0\.2"),
    ("workspace", lambda b, t: ((-1.0, -0.1, 0.0),), ValueError, r"^workspace must have length 2 \(the low corner, the high corner\)"),
    ("workspace", lambda b, t: ((-1.0, -0.1), (1.0, 0.1, 1.5)), ValueError, r"^workspace\[0\] must have length 3"),
    ("camera", lambda b, t: {"target": (0, 0, 1), "zoom": 2.0}, ValueError, r"^camera keys must be among .*\['zoom'\]"),
    ("camera", lambda b, t: "front", TypeError, r"^camera must be a dict"),
    ("urdf_flags", lambda b, t: ("URDF_NOT_A_FLAG",), ValueError, r"^urdf_flags\[0\] must name a pybullet URDF_\* flag"),
    ("urdf_flags", lambda b, t: ("URDF_USE_IMPLICIT_CYLINDER", "GUI"), ValueError, r"^urdf_flags\[1\] .*got 'GUI'"),
    ("urdf_flags", lambda b, t: "URDF_USE_IMPLICIT_CYLINDER", TypeError, r"^urdf_flags must be a sequence"),
    ("planner", lambda b, t: {"k": 8.0}, TypeError, r"^planner must be a PlannerParameters, got dict"),
    ("planner", lambda b, t: PlannerParameters(k=0.0), ValueError, r"^PlannerParameters\.k must be > 0, got 0\.0"),
    ("planner", lambda b, t: PlannerParameters(K=-1.0), ValueError, r"^PlannerParameters\.K must be > 0"),
    ("planner", lambda b, t: PlannerParameters(alpha=math.nan), ValueError, r"^PlannerParameters\.alpha must be > 0"),
    ("planner", lambda b, t: PlannerParameters(epsilon=0.0), ValueError, r"^PlannerParameters\.epsilon must be > 0"),
    ("planner", lambda b, t: PlannerParameters(rho=1.5), ValueError, r"^PlannerParameters\.rho must be in \(0, 1\]"),
    ("planner", lambda b, t: PlannerParameters(rho=0.0), ValueError, r"^PlannerParameters\.rho must be in \(0, 1\]"),
    ("point_radii", lambda b, t: ((0.05,) * 6, (0.05,) * 7), ValueError,
     r"^point_radii\[0\] must have length 7 \(one per key point of arm 1\)"),
    ("point_radii", lambda b, t: ((0.05,) * 7, (0.05,) * 6 + (0.0,)), ValueError, r"^point_radii\[1\]\[6\] must be > 0"),
    ("motor_acceleration", lambda b, t: 0.0, ValueError, r"^motor_acceleration must be > 0"),
    ("motor_acceleration", lambda b, t: (20.0,) * 7, ValueError, r"^motor_acceleration must have length 8"),
    ("motor_acceleration", lambda b, t: (20.0,) * 7 + (-1.0,), ValueError, r"^motor_acceleration\[7\] must be > 0"),
    ("cover_spacing", lambda b, t: 0.0, ValueError, r"^cover_spacing must be > 0"),
    ("cover_spacing", lambda b, t: math.inf, ValueError, r"^cover_spacing must be > 0, got inf"),
    ("cover_spacing", lambda b, t: "1", TypeError, r"^cover_spacing must be a number"),
    ("scenarios", lambda b, t: [], TypeError, r"^scenarios must be a dict"),
    ("scenarios", lambda b, t: {"x": b.nominal_q}, TypeError, r"^scenarios\['x'\] must be a Scenario"),
    ("scenarios", lambda b, t: {"": Scenario(b.nominal_q, _hold, 1.0)}, ValueError, r"^scenarios' names must be"),
    ("scenarios", lambda b, t: {"short": Scenario(b.nominal_q[:7], _hold, 1.0)}, ValueError,
     r"^scenarios\['short'\]\.q0 must have length 8"),
    ("scenarios", lambda b, t: {"out": Scenario(_with(b.nominal_q, 1, -2.1), _hold, 1.0)}, ValueError,
     r"^scenarios\['out'\]\.q0\[1\] must be in \[q_lower\[1\], q_upper\[1\]\] = \[-2, 2\], got -2\.1"),
    ("scenarios", lambda b, t: {"x": Scenario(b.nominal_q, _hold, 0.0)}, ValueError, r"^Scenario duration must be > 0"),
    ("scenarios", lambda b, t: {"x": Scenario(b.nominal_q, "circle", 1.0)}, TypeError, r"^Scenario reference must be"),
    ("scenarios", lambda b, t: {"x": Scenario(_with(b.nominal_q, 0, math.inf), _hold, 1.0)}, ValueError,
     r"^Scenario q0\[0\] must be finite"),
]


@pytest.mark.parametrize(("field", "bad", "error", "message"), CASES,
                         ids=[f"{case[0]}-{i}" for i, case in enumerate(CASES)])
def test_a_bad_field_is_refused_naming_it(modular, tmp_path, field, bad, error, message):
    """One field at a time made bad on the modular robot's spec: building it (or, for what needs the URDF,
    registering it) raises, naming the field; nothing is registered."""
    before = dict(ROBOTS)
    with pytest.raises(error, match=message):
        register_robot(replace(modular, name=BAD if field != "name" else bad(modular, tmp_path),
                               **({} if field == "name" else {field: bad(modular, tmp_path)})))
    assert ROBOTS == before


def test_a_good_spec_registers_normalised(modular):
    """The bad values above differ from a spec that registers: the modular robot's own fields, given as
    lists, a str path and numpy arrays, register and are stored as tuples and a Path."""
    spec = replace(modular, name=BAD, urdf=str(modular.urdf), q_lower=list(modular.q_lower),
                   nominal_q=np.array(modular.nominal_q), arm_joints=[list(arm) for arm in modular.arm_joints],
                   urdf_flags=["URDF_USE_IMPLICIT_CYLINDER"],
                   camera={key: modular.camera[key] for key in ("target", "distance")})
    assert register_robot(spec) is spec and get_robot(BAD) is spec
    assert spec.urdf == modular.urdf and isinstance(spec.urdf, Path)
    assert spec.q_lower == modular.q_lower and spec.nominal_q == modular.nominal_q
    assert spec.arm_joints == modular.arm_joints
    assert all(type(v) is float for v in spec.nominal_q)
    assert CAMERA_KEYS == env_module.CAMERA_KEYS  # the spec checks the env's camera terms


def test_the_enveloped_robot_is_accepted_and_not_validated_again(modular, monkeypatch):
    """``enveloped`` is built with dataclasses.replace (covering spheres added, point_radii set): its
    field checks pass, and neither it nor a replace() runs the URDF checks of ``validate``."""
    def refuse(self):
        raise AssertionError("validate() runs only in register_robot")

    monkeypatch.setattr(RobotSpec, "validate", refuse)
    spec = replace(modular, name=BAD)
    shield = spec.enveloped
    assert shield is not spec and shield.point_radii is not None
    assert [len(points) for points in shield.key_points] == [len(radii) for radii in shield.point_radii]
    assert shield.key_points[0][:7] == modular.key_points[0]
    assert replace(shield).enveloped.point_radii == shield.point_radii


# --- the starts ------------------------------------------------------------------------------------
def _close_q(base):
    """The modular robot's nominal start with both second joints bent 1.35 rad towards each other: every
    key point of one arm is beyond D from the other's except the pair (4, 4), 0.045 m apart (D = 0.15)."""
    q = np.array(base.nominal_q)
    q[1] += 1.35
    q[5] -= 1.35
    return tuple(q)


def test_a_start_with_key_points_too_close_is_refused(modular):
    q = _close_q(modular)
    d = modular.kinematics.state(np.array(q)).pair_distances()
    assert 0.04 < d[4, 4] < 0.05 and d.min() == d[4, 4]
    scenarios = {**modular.scenarios, "close": Scenario(q, _hold, 5.0)}
    before = dict(ROBOTS)
    with pytest.raises(ValueError, match=r"^robot 'bad_spec': scenarios\['close'\]\.q0 starts the arms too close: key "
                                         r"point 4 of arm 1 and key point 4 of arm 2 are 0\.04\d\d m apart, must keep "
                                         r">= 0\.1500 m \(safety_distance D\)"):
        register_robot(replace(modular, name=BAD, scenarios=scenarios))
    with pytest.raises(ValueError, match=r"^robot 'bad_spec': nominal_q starts the arms too close: key point 4"):
        register_robot(replace(modular, name=BAD, nominal_q=q))
    assert ROBOTS == before
    # bent 1.0 rad instead, the pair is 0.20 m apart: the same spec registers
    q = np.array(modular.nominal_q)
    q[1], q[5] = q[1] + 1.0, q[5] - 1.0
    spec = replace(modular, name=BAD, scenarios={"close": Scenario(tuple(q), _hold, 5.0)})
    assert register_robot(spec) is spec


# --- a small URDF with the joints the spec must tolerate or refuse --------------------------------------
L1, L2 = 0.3, 0.25
POINT_MASS = '<inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>'


def _link(name, length, radius=0.02):
    shape = (f'<origin xyz="{length / 2} 0 0" rpy="0 1.5707963 0"/>'
             f'<geometry><capsule radius="{radius}" length="{length}"/></geometry>')
    inertia = (f'<inertial><origin xyz="{length / 2} 0 0"/><mass value="0.5"/><inertia ixx="1e-4" iyy="1e-3" '
               'izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>')
    return f'<link name="{name}">{inertia}<visual>{shape}</visual><collision>{shape}</collision></link>'


def _joint(name, kind, parent, child, xyz="0 0 0", axis="0 -1 0", rpy="0 0 0"):
    limit = '<limit lower="-2.5" upper="2.5" velocity="2.0" effort="20"/>' if kind != "fixed" else ""
    if kind == "prismatic":
        limit = '<limit lower="0" upper="0.04" velocity="0.2" effort="20"/>'
    axis = "" if axis is None else f'<axis xyz="{axis}"/>'
    return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{xyz}" rpy="{rpy}"/>{axis}{limit}</joint>')


def _tiny_urdf(path, tip_kind="fixed", tip_axis=None, j2_axis="0 -1 0", gripper=False):
    """Two planar 2-link arms 0.7 m apart facing each other (tests/test_third_robot.py's robot); options:
    the tip joint's type and axis, arm a's second joint's axis, and a gripper: a prismatic finger (with
    a capsule) on each hand beside the chain, and a prismatic slider on the world, on neither arm."""
    parts = ['<?xml version="1.0"?><robot name="tiny">', f'<link name="world">{POINT_MASS}</link>']
    for arm, x, yaw in (("a", -0.35, 0.0), ("b", 0.35, 3.14159265)):
        parts += [f'<link name="{arm}_base">{POINT_MASS}</link>', _link(f"{arm}_l1", L1), _link(f"{arm}_l2", L2),
                  f'<link name="{arm}_ee">{POINT_MASS}</link>',
                  _joint(f"{arm}_mount", "fixed", "world", f"{arm}_base", f"{x} 0 0.5", None, f"0 0 {yaw}"),
                  _joint(f"{arm}_j1", "revolute", f"{arm}_base", f"{arm}_l1"),
                  _joint(f"{arm}_j2", "revolute", f"{arm}_l1", f"{arm}_l2", f"{L1} 0 0", j2_axis if arm == "a" else "0 -1 0"),
                  _joint(f"{arm}_tip", tip_kind, f"{arm}_l2", f"{arm}_ee", f"{L2} 0 0", tip_axis)]
        if gripper:
            parts += [_link(f"{arm}_finger", 0.04, 0.01),
                      _joint(f"{arm}_finger_joint", "prismatic", f"{arm}_l2", f"{arm}_finger", f"{L2} 0 0.02", "0 0 1")]
    if gripper:
        parts += [_link("slider", 0.1), _joint("slider_joint", "prismatic", "world", "slider", "0 0.5 0", "1 0 0")]
    path.write_text("".join(parts) + "</robot>")
    return path


def _tiny_spec(urdf, key_points=None, q0=(0.6, -0.9, -0.6, 0.9)):
    key_points = key_points or tuple((KeyPoint(f"{arm}_l1", (L1 / 2, 0, 0)), KeyPoint(f"{arm}_l2"),
                                      KeyPoint(f"{arm}_l2", (L2 / 2, 0, 0)), KeyPoint(f"{arm}_ee")) for arm in "ab")
    return RobotSpec(
        name=BAD, urdf=urdf, arm_joints=(("a_j1", "a_j2"), ("b_j1", "b_j2")), ee_links=("a_ee", "b_ee"),
        key_points=key_points, envelope_radius=0.03, safety_distance=0.08, task_axes=(0, 2),
        q_lower=(-2.5,) * 4, q_upper=(2.5,) * 4, qdot_max=(2.0,) * 4, scenarios={"hold": Scenario(q0, _hold, 1.0)},
        nominal_q=q0, random_spread=0.2, workspace=((-1, -0.1, -0.2), (1, 0.1, 1.2)),
        camera={"target": (0, 0, 0.5), "distance": 1.4, "yaw": 0.0, "pitch": -5.0})


def test_a_start_with_covering_spheres_too_close_is_refused(modular, tmp_path):
    """Key points only at the hands: with both arms stretched towards each other the hands are 0.4 m apart
    (D = 0.08) but the links overlap; the shield's rows (the spheres covering the capsules) refuse it."""
    hands = ((KeyPoint("a_ee"),), (KeyPoint("b_ee"),))
    spec = _tiny_spec(_tiny_urdf(tmp_path / "tiny.urdf"), hands, q0=(0.0, 0.0, 0.0, 0.0))
    assert spec.kinematics.state(np.zeros(4)).pair_distances()[0, 0] == pytest.approx(0.4)
    with pytest.raises(ValueError, match=r"^robot 'bad_spec': nominal_q starts the arms too close: covering sphere \d+ "
                                         r"of arm 1 \(link 'a_l\d', radius 0\.\d+ m\) and covering sphere \d+ of arm 2 "
                                         r"\(link 'b_l\d', radius 0\.\d+ m\) are 0\.\d{4} m apart, must keep >= "
                                         r"0\.\d{4} m \(their radii \+ safety_distance - 2 envelope_radius"):
        register_robot(spec)
    assert BAD not in ROBOTS
    apart = replace(spec, nominal_q=(0.6, -0.9, -0.6, 0.9), scenarios={})
    assert register_robot(apart) is apart


# --- the URDF's joints --------------------------------------------------------------------------------
def test_a_zero_axis_on_a_fixed_joint_is_ignored(tmp_path):
    """``<axis xyz="0 0 0">`` on a fixed joint (pybullet_data's Panda, panda_joint8): no warning, no NaN,
    the same kinematics as without the axis."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        zero = _tiny_spec(_tiny_urdf(tmp_path / "zero.urdf", tip_axis="0 0 0"))
        plain = _tiny_spec(_tiny_urdf(tmp_path / "plain.urdf"))
        q = np.array([0.3, -0.4, 0.2, 0.5])
        np.testing.assert_array_equal(zero.kinematics.state(q).arms[0].points, plain.kinematics.state(q).arms[0].points)
        assert np.all(np.isfinite(parse_urdf(zero.urdf)["a_ee"].axis))
    panda = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    if not panda.is_file():
        pytest.skip("pybullet_data has no franka_panda/panda.urdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        joints = parse_urdf(panda)
        assert joints["panda_link8"].kind == "fixed" and not np.any(joints["panda_link8"].axis)
        chain = ArmChain(joints, [f"panda_joint{i}" for i in range(1, 8)], "panda_hand", (KeyPoint("panda_link8"),))
        q = np.linspace(-0.5, 0.7, 7)
        hand = chain.state(q).ee
    client = bullet_client.BulletClient(connection_mode=pb.DIRECT)  # PyBullet's own forward kinematics
    try:
        body = client.loadURDF(str(panda), useFixedBase=True)
        index = {client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))}
        for i in range(7):
            client.resetJointState(body, index[f"panda_link{i + 1}"], q[i])
        expected = client.getLinkState(body, index["panda_hand"], computeForwardKinematics=True)[4]
    finally:
        client.disconnect()
    np.testing.assert_allclose(hand, expected, atol=1e-6)


def test_a_zero_axis_on_an_arm_revolute_joint_is_refused(tmp_path):
    spec = _tiny_spec(_tiny_urdf(tmp_path / "tiny.urdf", j2_axis="0 0 0"))
    with pytest.raises(ValueError, match=r"^robot 'bad_spec': arm_joints\[0\]\[1\] 'a_j2' is a revolute joint with axis "
                                         r"\[0\.0, 0\.0, 0\.0\]"):
        register_robot(spec)
    with pytest.raises(ValueError, match=r"'a_j2' is a revolute joint with axis"):
        DualArmKinematics(spec.urdf, spec.arm_joints, spec.ee_links, spec.key_points)


def test_a_prismatic_joint_on_an_arm_chain_is_refused(modular, tmp_path):
    spec = _tiny_spec(_tiny_urdf(tmp_path / "tiny.urdf", tip_kind="prismatic", tip_axis="1 0 0"))
    with pytest.raises(ValueError, match=r"the chain to ee_links\[0\] 'a_ee' passes joint 'a_tip' of type 'prismatic'"):
        register_robot(spec)
    assert BAD not in ROBOTS


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_prismatic_joints_outside_the_arms_are_tolerated(modular, tmp_path, mode):
    """A prismatic finger on each hand (beside the chain) and a prismatic slider on the world: the robot
    registers, the env runs shielded; each finger collides as part of its arm, the slider with nothing."""
    spec = _tiny_spec(_tiny_urdf(tmp_path / "gripper.urdf", gripper=True))
    assert parse_urdf(spec.urdf)["a_finger"].kind == "prismatic"
    register_robot(spec, env_id="dualarm/BadSpecGripper-v0")
    env = gym.make("dualarm/BadSpecGripper-v0", mode=mode, shield="rnn")
    try:
        env.reset(seed=0)
        sim = env.unwrapped.sim
        links = {sim.client.getJointInfo(sim.body, j)[12].decode(): j for j in range(sim.client.getNumJoints(sim.body))}
        assert links["a_finger"] in sim.arm_links[0] and links["b_finger"] in sim.arm_links[1]
        assert links["slider"] not in sim.arm_links[0] + sim.arm_links[1]
        env.action_space.seed(0)
        for _ in range(25):
            _, _, terminated, _, info = env.step(env.action_space.sample())
            assert not terminated and np.isfinite(info["min_distance"])
    finally:
        env.close()


def test_continuous_arm_joints_are_revolute_joints_without_limits(tmp_path):
    """URDF ``continuous`` joints (a wrist that turns without end) move the arm like revolute ones."""
    urdf = _tiny_urdf(tmp_path / "tiny.urdf")
    text = urdf.read_text()
    continuous = tmp_path / "continuous.urdf"
    continuous.write_text(text.replace('<joint name="a_j2" type="revolute">', '<joint name="a_j2" type="continuous">'))
    q = np.array([0.3, -0.7, 0.5, 1.1])
    states = [_tiny_spec(path).kinematics.state(q) for path in (urdf, continuous)]
    np.testing.assert_allclose(states[0].ee, states[1].ee, atol=1e-12)
    np.testing.assert_allclose(states[0].arms[0].ee_jacobian, states[1].arms[0].ee_jacobian, atol=1e-12)


def test_a_spec_without_a_camera_renders_its_workspace(tmp_path):
    """camera={} (the default): the env looks at the workspace box; the arms are in the picture."""
    spec = register_robot(replace(_tiny_spec(_tiny_urdf(tmp_path / "tiny.urdf")), name="no_camera", camera={}))
    try:
        env = env_module.DualArmEnv(robot="no_camera", render_mode="rgb_array", width=160, height=120)
        env.reset(seed=0)
        frame = env.render()
        env.close()
    finally:
        ROBOTS.pop(spec.name, None)
    assert frame.shape == (120, 160, 3)
    arm_pixels = (np.abs(frame.astype(int) - frame[0, 0]).sum(axis=-1) > 60).mean()
    assert 0.002 < arm_pixels < 0.5


def test_docs_list_every_robot_spec_field():
    """docs/robots.md's table names every RobotSpec field (a new field needs its row)."""
    import dataclasses

    table = (Path(__file__).resolve().parents[1] / "docs" / "robots.md").read_text()
    rows = {name.strip(" `") for line in table.splitlines() if line.startswith("| `")
            for name in line.split("|")[1].split(",")}
    assert {field.name for field in dataclasses.fields(RobotSpec)} <= rows


# --- deprecated names: same behaviour, a DeprecationWarning naming the new place --------------------
def test_planner_vocabulary_in_the_spec_is_deprecated_and_still_used(modular):
    """``RobotSpec(planner=, motor_acceleration=)`` warn (planners.register_robot_parameters) and still
    decide the planner's gains and the shield's motor model."""
    from planners import PlannerParameters as Moved
    from planners import Shield, parameters_of

    with pytest.warns(DeprecationWarning, match="register_robot_parameters"):
        spec = replace(modular, name=BAD, planner=Moved(K=50.0), motor_acceleration=np.full(8, 5.0))
    assert spec.motor_acceleration == (5.0,) * 8  # normalised to a tuple
    assert parameters_of(spec).planner.K == 50.0
    np.testing.assert_array_equal(parameters_of(spec).dynamic.accelerations(8), np.full(8, 5.0))
    shield = Shield(spec, "qp", dt=1e-3, mode="dynamic")
    assert shield.collision.K == 50.0 and np.all(shield.motor.acceleration == 5.0)
    import dualarm_env

    with pytest.warns(DeprecationWarning, match="planners.PlannerParameters"):
        assert dualarm_env.PlannerParameters is Moved
    with pytest.warns(DeprecationWarning, match="planners.PlannerParameters"):
        from dualarm_env.robots import PlannerParameters as Old
    assert Old is Moved


def test_old_geometry_names_are_deprecated_aliases(modular):
    with pytest.warns(DeprecationWarning, match="RobotSpec.enveloped"):
        assert modular.shield_robot is modular.enveloped
    arm = modular.kinematics.state(np.array(modular.nominal_q)).arms[0]
    np.testing.assert_array_equal(arm.key_joint_counts, arm.joint_counts[1:])
    assert arm.joint_counts[0] == len(modular.arm_joints[0])  # the end effector moves with every joint
    with pytest.warns(DeprecationWarning, match="joint_counts"):
        assert arm.frames is arm.joint_counts
    with pytest.warns(DeprecationWarning, match="key_joint_counts"):
        assert arm.key_frames is arm.key_joint_counts
