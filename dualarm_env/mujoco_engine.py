"""MuJoCo as the physics of an env (``physics="mujoco"``): the same robot, contacts and motors as PyBullet's.

The robot's URDF is loaded with MuJoCo's URDF importer (``MjSpec``), its visuals dropped and its fixed links
kept as bodies, so that every link has the frame the project's kinematics gives it. Collision shapes are
what PyBullet collides: primitives as they are, meshes as their convex hulls (MuJoCo always collides a mesh's
hull). Contacts are generated only for the pairs the env checks (explicit ``<pair>``s): arm 1 against arm 2,
the whole-body collision model's checked pairs (body.py) and every arm link against every obstacle. A
contact is a penetration when its distance is negative, of the kind ``safety.KINDS`` names.

Dynamic mode: each arm joint is driven by a velocity servo of gain kv = ``VELOCITY_GAIN`` x its URDF effort,
integrated implicitly (``implicitfast``, stable at the env's 2 ms for any gain), so that it reaches its
command within a step as PyBullet's velocity motors do. Its force stays within the effort by a bound on the
servo's input rather than on its output: each step the command is clipped to the velocity change the effort
can make in one step at the joint's inertia (the mass matrix's diagonal; ``advance``). A clamped output
would break the implicit step's linearisation of the servo as a damper and inject energy (a light joint
then runs away at 100+ rad/s). Gravity is off when the env compensates it, as in PyBullet's
dynamic mode. Joints that are not arm joints are removed: their links are welded where q = 0 puts them. One ``MjData`` per sub-env;
``advance`` steps every waiting sub-env in one loop of C calls.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path

import numpy as np

from dualarm_env.body import link_groups
from dualarm_env.kinematics import _rpy_matrix
from dualarm_env.robots.spec import TARGET_COLOURS

#: N m s / rad per N m of effort: the servo's gain (kv dt is 100x Baxter's largest joint inertia, 2.5 kg m^2)
VELOCITY_GAIN = 1000.0
#: m: PyBullet collides a mesh's convex hull grown by this margin (measured: its depths against the torso's
#: pieces exceed the exact hull's by 0.98 mm at the median); a pair with a mesh is in contact within it
MESH_MARGIN = 0.001
_IMPORT_HINT = "physics='mujoco' needs MuJoCo: pip install -e \".[mujoco]\" (or pip install mujoco)"


def _mujoco():
    try:
        import mujoco
    except ImportError as error:
        raise ImportError(_IMPORT_HINT) from error
    return mujoco


def _readable_meshes(text: str, urdf: Path) -> str:
    """The URDF's text with each collision mesh MuJoCo cannot read (COLLADA, .dae) replaced by an .obj of it,
    written once by trimesh into the cache folder (MuJoCo reads .obj, .stl and .msh; visuals are dropped)."""
    import hashlib
    import re

    from dualarm_env.envelope import _mesh_path

    def convert(match):
        filename = match.group(2)
        if not filename.lower().endswith(".dae"):
            return match.group(0)
        import trimesh

        from dualarm_env.robots.baxter_official import CACHE_DIR

        source = _mesh_path(filename, urdf)
        digest = hashlib.sha1(str(source.resolve()).encode()).hexdigest()[:10]
        target = Path(CACHE_DIR) / "mujoco_meshes" / f"{source.stem}_{digest}.obj"
        if not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            trimesh.load(source, force="mesh").export(target)
        return f"{match.group(1)}{target}{match.group(3)}"

    def collision(block):
        return re.sub(r'(<mesh[^>]*filename=")([^"]+)(")', convert, block.group(0))

    return re.sub(r"<collision\b.*?</collision>", collision, text, flags=re.DOTALL)


def _urdf_for_mujoco(urdf: Path) -> str:
    """The URDF's text with MuJoCo's compiler settings: no visuals, fixed links kept as bodies, meshes found
    beside the URDF, COLLADA meshes as .obj (``_readable_meshes``)."""
    text = _readable_meshes(urdf.read_text(), urdf)
    head = text.index(">", text.index("<robot")) + 1
    compiler = (f'<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true" '
                f'strippath="false" meshdir="{urdf.parent}"/></mujoco>')
    return text[:head] + compiler + text[head:]


def _checked_link_pairs(robot, world) -> dict:
    """(link, link) -> violation kind for every pair the env checks (as BulletSim enables them)."""
    groups = link_groups(robot)
    arms = [sorted(name for name, g in groups.items() if g == k) for k in (0, 1)]
    pairs = {tuple(sorted((a, b))): "collision" for a in arms[0] for b in arms[1]}
    if world is not None and world.model is not None:
        for pair in world.model.checked:
            pairs[tuple(sorted(pair))] = "body_collision"
    return pairs


def _add_obstacle(mujoco, body, item, name):
    f = dict(item.fields)
    geom = body.add_geom()
    geom.name = name
    if item.shape == "box":
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = list(f["half_extents"])
        geom.pos = list(f["position"])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, _rpy_matrix(f.get("rpy", (0.0, 0.0, 0.0))).ravel())
        geom.quat = quat.tolist()
    elif item.shape == "sphere":
        geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
        geom.size = [f["radius"], 0.0, 0.0]
        geom.pos = list(f["position"])
    elif item.shape == "capsule":
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.fromto = [*f["start"], *f["end"]]
        geom.size = [f["radius"], 0.0, 0.0]
    else:  # plane: the solid half-space behind the normal
        normal = np.array(f["normal"]) / np.linalg.norm(f["normal"])
        geom.type = mujoco.mjtGeom.mjGEOM_PLANE
        geom.size = [0.0, 0.0, 1.0]  # infinite for collisions
        geom.pos = list(f.get("point", (0.0, 0.0, 0.0)))
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, normal)
        geom.quat = quat.tolist()
    geom.contype = geom.conaffinity = 0
    return geom


#: m: the radius of the sphere whose inertia a payload has (model_errors.py)
PAYLOAD_RADIUS = 0.05


def payload_body(ee_link: str) -> str:
    """The name of the body that carries a payload at the hand ``ee_link``."""
    return f"payload/{ee_link}"


def build_model(robot, physics_dt: float, gravity: bool = True, world=None, payload: bool = False):
    """The MuJoCo model of ``robot`` (module docstring): (model, the arm joints' qpos addresses, dof addresses
    and actuator ids in arm-joint order, (geom id, geom id) -> violation kind of each checked pair, the arm
    joints' efforts)."""
    mujoco = _mujoco()
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(Path(robot.urdf)))
    spec.option.timestep = float(physics_dt)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, -9.81 if gravity else 0.0]
    arm_joints = [name for arm in robot.arm_joints for name in arm]
    links = {}  # geom name -> link
    for body in spec.bodies:
        for k, geom in enumerate(body.geoms):
            geom.name = f"{body.name}/{k}"
            geom.contype = geom.conaffinity = 0  # contacts only from the explicit pairs below
            links[geom.name] = body.name
    obstacle_names = []
    if world is not None:
        for i, item in enumerate(world.obstacles):
            name = f"obstacles[{i}]"
            _add_obstacle(mujoco, spec.worldbody, item, name)
            obstacle_names.append(name)
    by_link = {}
    for geom_name, link in links.items():
        by_link.setdefault(link, []).append(geom_name)
    kinds = {}
    meshes = {geom.name for geom in spec.geoms if geom.type == mujoco.mjtGeom.mjGEOM_MESH}

    def add_pair(ga, gb, kind):
        pair = spec.add_pair()
        pair.geomname1, pair.geomname2 = ga, gb
        if ga in meshes or gb in meshes:  # in contact (and pushed apart) within the margin, as in PyBullet
            pair.margin = MESH_MARGIN
        kinds[(ga, gb)] = kinds[(gb, ga)] = kind

    for (a, b), kind in _checked_link_pairs(robot, world).items():
        for ga in by_link.get(a, ()):
            for gb in by_link.get(b, ()):
                add_pair(ga, gb, kind)
    groups = link_groups(robot)
    for name in obstacle_names:
        for link, group in groups.items():
            if group is None:
                continue
            for g in by_link.get(link, ()):
                add_pair(g, name, "obstacle_collision")
    if payload:  # massless until set_model gives it one: a point mass at each hand's frame
        for link in robot.ee_links:
            body = spec.body(link).add_body()
            body.name, body.mass, body.inertia, body.explicitinertial = payload_body(link), 0.0, [0.0] * 3, True
    floor = spec.worldbody.add_geom()  # drawn only: no other geom's affinity meets its type, no pair names it
    floor.name, floor.type, floor.size = "floor", mujoco.mjtGeom.mjGEOM_PLANE, [2.0, 2.0, 0.01]
    floor.rgba, floor.contype, floor.conaffinity = [0.8, 0.8, 0.78, 1.0], 1, 0  # (0, 0) would be discarded
    light = spec.worldbody.add_light()
    light.pos, light.dir, light.diffuse = [0.0, 0.0, 4.0], [0.0, 0.0, -1.0], [0.7, 0.7, 0.7]
    model0 = spec.compile()
    efforts = {}  # the URDF's effort (the importer's actuator force range), 1 kN where it gives none
    for name in arm_joints:
        j = model0.joint(name)
        efforts[name] = float(model0.jnt_actfrcrange[j.id][1]) if model0.jnt_actfrclimited[j.id] else 1e3
    held = [joint for joint in spec.joints if joint.name not in arm_joints]
    held_names = {joint.name for joint in held}
    for eq in list(spec.equalities):  # the importer's mimic equalities between joints that go
        if eq.name1 in held_names or eq.name2 in held_names:
            spec.delete(eq)
    for joint in held:  # welded at zero, where the kinematics places its links (an equality would be soft,
        spec.delete(joint)  # and the stiff servos' implicit step overpowers it: fingers swing by decimetres)
    for joint in spec.joints:  # the importer clamps each joint's actuator force at its effort: bounded by input
        if joint.name in arm_joints:
            joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for name in arm_joints:
        effort = efforts[name]
        actuator = spec.add_actuator()
        actuator.name = f"velocity/{name}"
        actuator.target = name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.set_to_velocity(kv=VELOCITY_GAIN * effort)
    model = spec.compile()
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in arm_joints])
    vadr = np.array([model.jnt_dofadr[model.joint(n).id] for n in arm_joints])
    actuators = np.array([model.actuator(f"velocity/{n}").id for n in arm_joints])
    geom_kinds = {}
    for (ga, gb), kind in kinds.items():
        geom_kinds[(model.geom(ga).id, model.geom(gb).id)] = kind
    return model, qadr, vadr, actuators, geom_kinds, np.array([efforts[name] for name in arm_joints])


def _mj_step_address() -> int:
    """The address of ``mj_step`` in the MuJoCo library the bindings loaded."""
    import ctypes

    mujoco = _mujoco()
    library = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*")) or sorted(
        Path(mujoco.__file__).parent.glob("libmujoco*.dylib")) or sorted(Path(mujoco.__file__).parent.glob("mujoco*.dll"))
    if not library:
        raise RuntimeError(f"MuJoCo's library is not beside its bindings in {Path(mujoco.__file__).parent}")
    return ctypes.cast(ctypes.CDLL(str(library[0])).mj_step, ctypes.c_void_p).value


class MuJoCoEngine:
    """One ``MjData`` per sub-env of one compiled model (physics.Engine's methods; module docstring)."""

    name = "mujoco"

    def __init__(self, robot, physics_dt: float, num_envs: int = 1, dynamic: bool = False, gravity: bool = True,
                 world=None, gui: bool = False, first=None, payload: bool = False):
        if gui:
            raise ValueError("render_mode='human' needs physics='pybullet' (MuJoCo frames: render_mode='rgb_array')")
        self.mujoco = _mujoco()
        self.robot, self.physics_dt, self.world = robot, float(physics_dt), world
        self.dynamic, self.gravity, self.num_envs = bool(dynamic), bool(gravity), int(num_envs)
        self.payload = bool(payload)  # then each sub-env has its own model: its payload's mass is the model's
        built = build_model(robot, physics_dt, gravity, world, self.payload) if first is None else first._built
        self._built = built
        self.model, self._qadr, self._vadr, self._actuators, self._kinds, self._efforts = built
        model = self.model  # the arm joints' entries of M's diagonal (each sparse row's last: MuJoCo's CSR layout)
        self._diagonal = (model.M_rowadr + model.M_rownnz - 1)[self._vadr]
        self._models = [self.model]
        if self.payload:
            self._models = [copy.copy(self.model) for _ in range(self.num_envs)]
            if first is not None:
                self._models[0] = first.models(0)
            self._payloads = [model.body(payload_body(link)).id for link in robot.ee_links]
        self._data = [self.mujoco.MjData(self.models(i)) for i in range(self.num_envs)]
        if first is not None:
            self._data[0] = first.data(0)
        self._renderer = None
        self._pack = self._make_pack()
        if first is not None:
            self._pack[2][0] = first._pack[2][0]  # sub-env 0's effort scale

    def models(self, i: int):
        """Sub-env i's ``MjModel`` (one shared by all unless the hands carry payloads)."""
        return self._models[i if self.payload else 0]

    def data(self, i: int):
        """Sub-env i's ``MjData``."""
        return self._data[i]

    def _set(self, d, q, qdot):
        d.qpos[self._qadr] = q
        d.qvel[self._vadr] = qdot

    def reset(self, i, q, qdot):
        d = self._data[i]
        self.mujoco.mj_resetData(self.models(i), d)
        self._set(d, q, qdot)
        self.mujoco.mj_forward(self.models(i), d)
        if self.payload:
            self._weigh(i)

    def set_model(self, i, effort_scale, payload):
        self._pack[2][i] = self._efforts * self.physics_dt * float(effort_scale)
        if payload and not self.payload:
            raise ValueError("this engine was made without payloads (MuJoCoEngine(payload=True))")
        if self.payload:
            self._carry(self.models(i), payload)
            self._weigh(i)

    def _carry(self, model, mass):
        """``mass`` kg at each hand of ``model``: a solid sphere of ``PAYLOAD_RADIUS``."""
        model.body_mass[self._payloads] = mass
        model.body_inertia[self._payloads] = 0.4 * mass * PAYLOAD_RADIUS ** 2

    def motor_reach_scale(self, effort_scale, payload, samples: int = 256):
        """Engine.motor_reach_scale, measured over ``samples`` random q within the limits (seeded): per joint
        the smallest ratio of (effort_scale x effort - the payloads' weight torque) / inertia with them to
        effort / inertia without them. The inertia is the mass matrix's diagonal, as the servos' reach is."""
        mujoco = self.mujoco
        if payload and not self.payload:
            raise ValueError("this engine was made without payloads (MuJoCoEngine(payload=True))")
        model = copy.copy(self.models(0))
        data = mujoco.MjData(model)
        lower, upper, _ = self.robot.limits
        rng = np.random.default_rng(0)
        jacp, worst = np.zeros((3, model.nv)), np.full(self.robot.n, np.inf)
        for _ in range(samples):
            q = rng.uniform(lower, upper)
            inertia = []
            for mass in (0.0, payload):
                if self.payload:
                    self._carry(model, mass)
                self._set(data, q, np.zeros_like(q))
                mujoco.mj_forward(model, data)
                inertia.append(data.M[self._diagonal].copy())
            weight = np.zeros(self.robot.n)
            for body in self._payloads if self.payload else ():
                mujoco.mj_jacBody(model, data, jacp, None, body)
                weight += 9.81 * payload * np.abs(jacp[2, self._vadr])
            ratio = (effort_scale * self._efforts - weight) / inertia[1] / (self._efforts / inertia[0])
            worst = np.minimum(worst, ratio)
        return worst

    def _weigh(self, i):
        """The payloads' weight on sub-env i's hands: MuJoCo's gravity where it is on, else an applied force
        (the env's gravity compensation knows nothing of them)."""
        d = self._data[i]
        for body in self._payloads:
            d.xfrc_applied[body] = 0.0
            if not self.gravity:
                d.xfrc_applied[body, 2] = -9.81 * self.models(i).body_mass[body]

    def advance(self, indices, commands):
        from dualarm_env.batch import engine_step  # the batched kernels' own step: one arithmetic for both

        q, qdot = np.empty((len(indices), self.robot.n)), np.empty((len(indices), self.robot.n))
        pack = self._pack
        for row, i in enumerate(indices):
            engine_step(i, commands[row], q[row], qdot[row], *pack)
        return q, qdot

    def _collide(self, i, q, qdot):
        d = self._data[i]
        if not self.dynamic:  # the integrator's state; dynamic mode: the state of the last step
            self._set(d, q, qdot)
            self.mujoco.mj_kinematics(self.models(i), d)
            self.mujoco.mj_collision(self.models(i), d)
        return d

    def penetrations(self, i, q=None, qdot=None) -> dict:
        """kind -> deepest penetration (m) at sub-env i's state."""
        d = self._collide(i, q, qdot)
        depths = {}
        for c in d.contact[:d.ncon] if d.ncon else ():
            depth = c.includemargin - c.dist  # the pair's margin (MESH_MARGIN or 0) less the distance
            if depth <= 0.0:
                continue
            kind = self._kinds.get((int(c.geom[0]), int(c.geom[1])))
            if kind is not None:
                depths[kind] = max(depths.get(kind, 0.0), float(depth))
        return depths

    def contact_kinds(self, i, q, qdot):
        return set(self.penetrations(i, q, qdot))

    def show(self, i, q, qdot):
        if not self.dynamic:
            d = self._data[i]
            self._set(d, q, qdot)
            self.mujoco.mj_kinematics(self.models(i), d)

    def render(self, i, q, qdot, width, height, camera, targets=None):
        mujoco = self.mujoco
        if self._renderer is None or (self._renderer.width, self._renderer.height) != (width, height):
            try:
                self._renderer = mujoco.Renderer(self.models(i), height, width)
            except Exception as error:
                raise RuntimeError(
                    f"MuJoCo cannot render here ({error}): it needs an OpenGL backend, named by the environment "
                    f"variable MUJOCO_GL (egl or osmesa; now {os.environ.get('MUJOCO_GL')!r})") from error
        self.show(i, q, qdot)
        self.models(i).vis.global_.fovy = camera.get("fov", 60.0)
        view = mujoco.MjvCamera()  # PyBullet's yaw and pitch (sim.py) as MuJoCo's azimuth and elevation
        view.lookat[:] = camera["target"]
        view.distance, view.azimuth, view.elevation = camera["distance"], camera["yaw"] + 90.0, camera["pitch"]
        self._renderer.update_scene(self._data[i], camera=view)
        if targets is not None:  # the references, coloured as PyBullet's frames draw them
            scene = self._renderer.scene
            for x, colour in zip(np.asarray(targets), TARGET_COLOURS):
                if scene.ngeom >= scene.maxgeom:
                    break
                world = np.zeros(3)
                world[list(self.robot.task_axes)] = x
                mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, [0.025, 0, 0], world,
                                    np.eye(3).ravel(), np.array(colour, dtype=np.float32))
                scene.ngeom += 1
        return self._renderer.render()

    @property
    def kernel_pack(self) -> tuple:
        """What batch.py needs to step these sub-envs inside its kernels (``_make_pack``): the same arrays
        ``set_model`` changes."""
        return self._pack

    def _make_pack(self) -> tuple:
        """What batch.py needs to step these sub-envs inside its kernels (``batch.engine_step``, the same
        arithmetic as ``advance``): per sub-env the addresses of its MjData, qpos, qvel, ctrl, M and the model,
        (N, 6) uint64; per arm joint its qpos, dof, actuator and M-diagonal indices, (4, n); per sub-env and arm
        joint its effort times the step (the velocity change one step makes at unit inertia; ``set_model``
        scales it), (N, n); the address of ``mj_step``, (1,)."""
        addresses = np.array([[d._address, d.qpos.ctypes.data, d.qvel.ctypes.data, d.ctrl.ctypes.data,
                               d.M.ctypes.data, self.models(i)._address] for i, d in enumerate(self._data)],
                             dtype=np.uint64)
        joints = np.array([self._qadr, self._vadr, self._actuators, self._diagonal], dtype=np.int64)
        reach = np.repeat((self._efforts * self.physics_dt)[None], self.num_envs, axis=0)
        return addresses, joints, reach, np.array([_mj_step_address()], dtype=np.uint64)

    def widened(self, num_envs):
        return MuJoCoEngine(self.robot, self.physics_dt, num_envs, dynamic=self.dynamic, gravity=self.gravity,
                            world=self.world, first=self, payload=self.payload)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._data = []
