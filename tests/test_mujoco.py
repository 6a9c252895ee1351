"""MuJoCo as the env's physics (dualarm_env/mujoco_engine.py): the same robot as the project's kinematics, the
same contacts as PyBullet's, checked pair by pair."""

import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from frames import target_pixels

from dualarm_env import get_robot
from dualarm_env.body import CollisionWorld
from dualarm_env.physics import PyBulletEngine

mujoco = pytest.importorskip("mujoco")
from dualarm_env.mujoco_engine import MuJoCoEngine

ROBOTS = ("modular", "baxter", "dual_iiwa")


def _robot(name):
    if name == "dual_iiwa":
        pytest.importorskip("examples.dual_iiwa")
    return get_robot(name)


@pytest.mark.parametrize("name", ROBOTS)
def test_every_key_point_and_hand_where_the_kinematics_puts_it(name):
    """1,000 random q within the limits: MuJoCo's body frames carry each hand and each envelope point (the key
    points and the covering spheres, ``robot.enveloped``) to where the project's kinematics puts them."""
    robot = _robot(name)
    engine = MuJoCoEngine(robot, 0.002)
    model, data = engine.model, engine.data(0)
    kinematics = robot.enveloped.kinematics
    lower, upper, _ = robot.limits
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(1000):
        q = rng.uniform(lower, upper)
        engine.show(0, q, np.zeros_like(q))
        state = kinematics.state(q)
        for arm, (points, frames) in enumerate(zip((s.points for s in state.arms), kinematics.arms)):
            ee = data.xpos[model.body(robot.ee_links[arm]).id]
            worst = max(worst, np.abs(ee - state.ee[arm]).max())
            for k, point in enumerate(robot.enveloped.key_points[arm]):
                body = model.body(point.link).id
                x = data.xpos[body] + data.xmat[body].reshape(3, 3) @ np.asarray(point.offset)
                worst = max(worst, np.abs(x - points[1 + k]).max())
    assert worst < 1e-9


OBSTACLES = ({"shape": "box", "position": [0.5, -0.3, 0.9], "half_extents": [0.15, 0.1, 0.05], "rpy": [0.2, 0.1, 0.5]},
             {"shape": "sphere", "position": [0.6, 0.3, 1.1], "radius": 0.08},
             {"shape": "capsule", "start": [0.4, 0.0, 0.6], "end": [0.7, 0.1, 0.8], "radius": 0.04})


@pytest.mark.parametrize("name, obstacles", [("modular", ()), ("baxter", ()), ("baxter", OBSTACLES)],
                         ids=["modular", "baxter", "baxter-obstacles"])
def test_contacts_are_pybullets_pair_by_kind(name, obstacles):
    """10,000 random states (the whole body checked): MuJoCo and PyBullet name the same kinds in contact
    wherever PyBullet's closest checked pair is more than 1 mm from contact, and agree on the depth within
    1 mm where both report one (measured: 3e-16 m on the modular robot's capsules, 0.65 mm on Baxter's
    cylinders and mesh pieces)."""
    robot = _robot(name)
    world = CollisionWorld(robot, True, obstacles)
    engine, bullet = MuJoCoEngine(robot, 0.002, world=world), PyBulletEngine(robot, 0.002, world=world)
    sim = bullet.sim(0)
    lower, upper, _ = robot.limits
    rng = np.random.default_rng(1)
    near, contacts, obstacle_contacts, depths = 0, 0, 0, []
    for _ in range(10_000):
        q = rng.uniform(lower, upper)
        ours = engine.penetrations(0, q, np.zeros_like(q))
        sim.set_state(q, np.zeros_like(q))
        theirs = sim._contacts()
        if set(ours) != set(theirs):  # allowed only within 1 mm of contact, where the two may round apart
            assert _closest_checked_gap(sim) < 1e-3, (q.tolist(), ours, theirs)
            near += 1
            continue
        contacts += bool(theirs)
        obstacle_contacts += "obstacle_collision" in theirs
        depths += [(theirs[kind], ours[kind]) for kind in ours]
    assert near < 20 and contacts > 500
    if obstacles:
        assert obstacle_contacts > 100
    theirs, ours = np.array(depths).T
    # where two capsules cross, PyBullet's depth is not the penetration (13.7 cm reported where the axes
    # meet and the radii overlap by 4 cm): compared below 2 cm, where both are the penetration
    shallow = theirs < 0.02
    assert shallow.sum() > 100 and np.abs(theirs - ours)[shallow].max() < 1e-3


def _closest_checked_gap(sim) -> float:
    """The smallest |signed distance| (m) of the pairs the client checks, at its current state (the robot's
    pairs and every link against every obstacle)."""
    import pybullet as p

    gaps = [abs(c[8]) for (a, b) in sim._kinds
            for c in p.getClosestPoints(sim.body, sim.body, 0.01, a, b, physicsClientId=sim._id)]
    gaps += [abs(c[8]) for obstacle in sim.obstacle_ids
             for c in p.getClosestPoints(sim.body, obstacle, 0.01, physicsClientId=sim._id)]
    return min(gaps, default=np.inf)


def test_the_engine_is_chosen_by_name_and_a_bad_name_is_refused():
    env = gym.make("dualarm/Modular-v1", physics="mujoco")
    u = env.unwrapped
    assert u.physics == "mujoco" and isinstance(u.engine, MuJoCoEngine)
    with pytest.raises(AttributeError, match="physics='mujoco'"):
        _ = u.sim
    env.close()
    with pytest.raises(ValueError, match="physics.*pybullet.*mujoco"):
        gym.make("dualarm/Modular-v1", physics="bullet")


def test_the_servos_reach_their_command_within_the_effort():
    """A step of 0.5 rad/s from rest: each servo gets there at the rate its effort allows at its inertia (the
    modular robot's light links within a step), and no joint runs away (the failure of a clamped servo)."""
    robot = _robot("baxter")
    engine = MuJoCoEngine(robot, 0.002, dynamic=True, gravity=False)
    q0 = np.array(robot.nominal_q, dtype=float)
    engine.reset(0, q0, np.zeros_like(q0))
    for step in range(200):
        _, qdot = engine.advance(np.array([0]), np.full((1, robot.n), 0.5))
        assert np.all(np.abs(qdot) < 0.6), (step, qdot)
    assert np.abs(qdot - 0.5).max() < 1e-3


def test_collada_collision_meshes_are_converted_for_mujoco(tmp_path):
    """MuJoCo cannot read COLLADA (.dae): a collision mesh in it becomes an .obj of the same vertices (written
    by trimesh); other meshes and visuals are left as they are."""
    import trimesh

    from dualarm_env.mujoco_engine import _readable_meshes

    box = trimesh.creation.box((0.1, 0.2, 0.3))
    box.export(tmp_path / "part.dae")
    box.export(tmp_path / "part.stl")
    urdf = tmp_path / "robot.urdf"
    text = ('<robot name="r"><link name="a"><visual><geometry><mesh filename="part.dae"/></geometry></visual>'
            '<collision><geometry><mesh filename="part.dae"/></geometry></collision>'
            '<collision><geometry><mesh filename="part.stl"/></geometry></collision></link></robot>')
    out = _readable_meshes(text, urdf)
    visual, first, second = (part.split('"')[0] for part in out.split('filename="')[1:])
    assert visual == "part.dae" and second == "part.stl" and first.endswith(".obj")
    converted = trimesh.load(first, force="mesh")
    assert np.allclose(np.sort(converted.vertices, axis=0), np.sort(box.vertices, axis=0))


def test_the_official_baxter_urdf_loads_in_mujoco():
    """The official Baxter URDF (primitives for collision, COLLADA visuals): the hands where the kinematics
    puts them."""
    from dataclasses import replace

    from dualarm_env.robots import baxter_official

    if not baxter_official.is_available():
        pytest.skip("the official URDF needs example-robot-data (the meshes extra)")
    robot = replace(get_robot("baxter"), name="baxter_official_mujoco", urdf=baxter_official.official_urdf_path())
    engine = MuJoCoEngine(robot, 0.002)
    model, data = engine.model, engine.data(0)
    lower, upper, _ = robot.limits
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = rng.uniform(lower, upper)
        engine.show(0, q, np.zeros_like(q))
        state = robot.kinematics.state(q)
        for arm, link in enumerate(robot.ee_links):
            assert np.abs(data.xpos[model.body(link).id] - state.ee[arm]).max() < 1e-9
    # dynamic mode with gravity on: the links of the joints outside the arms (head pan, the grippers' fingers)
    # stay where q = 0 puts them relative to their parents
    assert model.njnt == robot.n
    engine = MuJoCoEngine(robot, 0.002, dynamic=True, gravity=True)
    data, q0 = engine.data(0), np.array(robot.nominal_q, dtype=float)
    engine.reset(0, q0, np.zeros_like(q0))
    held = [model.body(name).id for name in ("head", "r_gripper_l_finger", "l_gripper_r_finger")]

    def relative():
        return np.array([data.xmat[b].reshape(3, 3).T @ (data.xpos[b] - data.xpos[model.body_parentid[b]])
                         for b in held])

    start = relative()
    for step in range(300):
        engine.advance(np.array([0]), np.where((np.arange(robot.n) + step // 50) % 2, 0.5, -0.5)[None])
    assert np.abs(relative() - start).max() < 1e-9


def test_frames_need_an_opengl_backend_and_say_so():
    """A frame of the right size where MuJoCo finds an OpenGL backend (MUJOCO_GL), else a RuntimeError that
    names the variable; the frame shows both targets' markers."""
    env = gym.make("dualarm/Modular-v1", physics="mujoco", render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    try:
        frame = env.render()
    except RuntimeError as error:
        assert "MUJOCO_GL" in str(error)
    else:
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8 and frame.std() > 0
        assert min(target_pixels(frame)) > 0
    env.close()


def test_frames_with_egl_show_each_arm_s_target_in_its_colour(tmp_path):
    """With MUJOCO_GL=egl (read when mujoco is imported, so in a fresh process) a frame shows both targets'
    markers, each arm's in its own colour (the other arm's target moved out of view leaves only its colour),
    and none without targets; skipped where MuJoCo finds no EGL, failed on any other error."""
    script = (
        "import sys\n"
        "try:\n"
        "    import gymnasium as gym, numpy as np, dualarm_env\n"
        "    env = gym.make('dualarm/Modular-v1', physics='mujoco', render_mode='rgb_array', width=320, height=240)\n"
        "    env.reset(seed=0)\n"
        "    frame = env.render()\n"
        "except Exception as error:\n"
        "    if any(word in str(error) for word in ('EGL', 'OpenGL', 'MUJOCO_GL')):\n"
        "        print('NO-EGL', error); raise SystemExit\n"
        "    raise\n"
        "sys.path.insert(0, sys.argv[1]); from frames import target_pixels\n"
        "u = env.unwrapped\n"
        "print('DRAWN', *target_pixels(frame))\n"
        "for arm in (0, 1):\n"
        "    targets = np.array(u.target()[0], dtype=float); targets[1 - arm] += 50.0\n"
        "    print('ARM', arm, *target_pixels(u.engine.render(0, u.q, u.qdot, 320, 240, u.camera, targets)))\n"
        "u.reference = None\n"
        "print('UNDRAWN', *target_pixels(env.render()))\n")
    done = subprocess.run([sys.executable, "-c", script, str(Path(__file__).parent)], capture_output=True, text=True,
                          check=False, env={**os.environ, "MUJOCO_GL": "egl", "NUMBA_NUM_THREADS": "1"}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = {line.split()[0]: line.split()[1:] for line in done.stdout.splitlines() if line.split()}
    if "NO-EGL" in lines:
        pytest.skip("MuJoCo finds no EGL here: " + " ".join(lines["NO-EGL"]))
    assert min(map(int, lines["DRAWN"])) > 5 and list(map(int, lines["UNDRAWN"])) == [0, 0]
    arm_lines = [line.split()[1:] for line in done.stdout.splitlines() if line.startswith("ARM ")]
    for arm, *shown in ([int(v) for v in line] for line in arm_lines):
        assert shown[arm] > 5 and shown[1 - arm] == 0, (arm, shown)
    assert len(arm_lines) == 2
