"""The whole robot kept safe (dualarm_env/body.py, world.py): the collision model's rule, obstacles checked
as given, and a detector that reports every checked contact at the substep it happens, judged by an
independent PyBullet client (tests/body_oracle.py)."""

import warnings
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from body_oracle import BodyOracle

from dualarm_env import get_robot
from dualarm_env.body import START_GAP, CollisionWorld, adjacent_pairs, collision_model, link_groups
from dualarm_env.env import DualArmEnv
from dualarm_env.robots.spec import RobotSpec
from dualarm_env.world import obstacle
from planners.attacks import toward_the_body


def test_baxters_model_follows_the_setup_assistants_rule():
    robot = get_robot("baxter")
    model = collision_model(robot)
    # a link without geometry joins its neighbours: the torso carries each shoulder through its arm mount
    assert ("right_upper_shoulder", "torso") in adjacent_pairs(robot)
    assert model.allowed[("right_upper_shoulder", "torso")] == "adjacent"
    for pair, reason in model.allowed.items():
        seen = model.counts.get(pair, 0)
        assert reason != "never" or seen == 0
        assert reason != "always" or seen >= 0.95 * model.samples
    for pair, kind in model.checked.items():
        assert 0 < model.counts.get(pair, 0) < 0.95 * model.samples
        assert kind == ("arm_self" if None not in (model.groups[pair[0]], model.groups[pair[1]]) else "arm_body")
    # the torso against each forearm, both classes; the cylinders that meet at a joint: their covers overlap
    assert model.checked[("right_lower_forearm", "torso")] == "arm_body"
    assert model.checked[("left_hand_link", "left_upper_shoulder")] == "arm_self"
    for side in ("left", "right"):
        assert model.allowed[(f"{side}_upper_elbow", f"{side}_upper_shoulder")] == "cover"
        assert model.allowed[(f"{side}_upper_forearm", f"{side}_wrist")] == "cover"
    assert 0 < model.counts[("left_upper_elbow", "left_upper_shoulder")] < 0.95 * model.samples
    # no pair of two fixed links, none across the arms (those are always checked)
    groups = link_groups(robot)
    assert all(not ({groups[a], groups[b]} == {0, 1} or groups[a] is groups[b] is None) for a, b in model.checked)


def _variant(spec, **changes) -> RobotSpec:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return replace(spec, **changes)


def test_the_specs_pairs_override_the_rule():
    base = get_robot("modular")
    derived = collision_model(base)
    pair = ("arm1_link1", "arm1_link4")
    assert derived.checked[pair] == "arm_self"
    allowed = _variant(base, name="modular_allowing", allowed_collisions=(pair,))
    assert collision_model(allowed).allowed[pair] == "spec" and pair not in collision_model(allowed).checked
    never = next(p for p, reason in derived.allowed.items() if reason == "never")
    checked = _variant(base, name="modular_checking", checked_collisions=(never,))
    assert collision_model(checked).checked[never] == "arm_self"
    bad = _variant(base, name="modular_bad", allowed_collisions=(("arm1_link1", "arm2_link1"),))
    with pytest.raises(ValueError, match="allowed_collisions pair"):
        collision_model(bad)


@pytest.mark.parametrize("spec, match", [
    ({"shape": "cube", "position": [0, 0, 0]}, r"obstacles\[0\].shape must be one of"),
    ({"shape": "box", "position": [0, 0, 0]}, r"obstacles\[0\] \(box\) needs the field\(s\) \['half_extents'\]"),
    ({"shape": "box", "position": [0, 0, 0], "half_extents": [0.1, 0, 0.1]}, r"obstacles\[0\].half_extents must be"),
    ({"shape": "sphere", "position": [0, 0], "radius": 0.1}, r"obstacles\[0\].position must be 3 finite numbers"),
    ({"shape": "sphere", "position": [0, 0, 0], "radius": -0.1}, r"obstacles\[0\].radius must be a number in"),
    ({"shape": "sphere", "position": [0, 0, np.nan], "radius": 0.1}, r"obstacles\[0\].position must be 3 finite"),
    ({"shape": "capsule", "start": [0, 0, 0], "end": [0, 0, 0], "radius": 0.1}, r"start and end coincide"),
    ({"shape": "plane", "normal": [0, 0, 0]}, r"obstacles\[0\].normal must be a non-zero vector"),
    ({"shape": "plane", "normal": [0, 0, 1], "size": 3}, r"obstacles\[0\] \(plane\) has unknown field\(s\) \['size'\]"),
    ({"shape": "sphere", "position": [500, 0, 0], "radius": 0.1}, r"obstacles\[0\].position must lie within"),
    ("box", r"obstacles\[0\] must be a dict"),
])
def test_bad_obstacles_are_refused_naming_the_obstacle_and_the_field(spec, match):
    with pytest.raises(ValueError, match=match):
        DualArmEnv("modular", obstacles=[spec])


def test_obstacles_must_be_a_list():
    with pytest.raises(ValueError, match="obstacles must be None or a list"):
        DualArmEnv("modular", obstacles={"shape": "sphere", "position": [0, 0, 1], "radius": 0.1})


def test_piece_distances_are_never_more_than_the_true_ones():
    """The world's point distances (exact for spheres and capsules, max over faces for a box) against a
    dense sampling of each shape: never above the true distance, and equal where a face is nearest."""
    from dualarm_env.world import Pieces, _piece_distance

    pieces = Pieces()
    for item in (obstacle({"shape": "box", "position": [0.3, -0.2, 0.5], "half_extents": [0.1, 0.2, 0.05],
                           "rpy": [0.3, -0.2, 0.9]}),
                 obstacle({"shape": "capsule", "start": [0, 0, 0], "end": [0.2, 0.1, 0.3], "radius": 0.05}),
                 obstacle({"shape": "sphere", "position": [1, 1, 1], "radius": 0.2}),
                 obstacle({"shape": "plane", "normal": [0, 0, 2], "point": [0, 0, 0.7]})):
        pieces.add_obstacle(item, "x", 1)
    arrays = pieces.arrays()
    rng = np.random.default_rng(0)
    from dualarm_env.kinematics import _rpy_matrix
    R = _rpy_matrix((0.3, -0.2, 0.9))
    samples = {0: (rng.uniform(-1, 1, (20000, 3)) * [0.1, 0.2, 0.05]) @ R.T + [0.3, -0.2, 0.5]}
    t = rng.uniform(0, 1, (20000, 1))
    ball = rng.normal(size=(20000, 3))
    ball *= 0.05 * rng.uniform(0, 1, (20000, 1)) ** (1 / 3) / np.linalg.norm(ball, axis=1, keepdims=True)
    samples[1] = t * [0.2, 0.1, 0.3] + ball
    samples[2] = [1, 1, 1] + 4 * ball
    for _ in range(200):
        x = rng.uniform(-1, 1.5, 3)
        for i, points in samples.items():
            d, *_ = _piece_distance(*x, i, arrays)
            assert d <= np.linalg.norm(points - x, axis=1).min() + 1e-9
        d, *_ = _piece_distance(*x, 3, arrays)
        assert d == pytest.approx(x[2] - 0.7)
    d, u0, u1, u2 = _piece_distance(0.0, 0.0, -0.1, 1, arrays)  # below the capsule's start: exact
    assert d == pytest.approx(0.05) and (u0, u1, u2) == pytest.approx((0, 0, -1))


@pytest.mark.parametrize("x, normals", [
    ((0.32, 0.0, 0.0), [(1, 0, 0)]),  # the +x face alone: the next face is 0.2 m lower
    ((0.32, 0.195, 0.0), [(1, 0, 0), (0, 1, 0)]),  # near the edge: +y 0.025 below +x, within FACE_BAND
    ((0.32, 0.21, 0.115), [(1, 0, 0), (0, 0, 1), (0, 1, 0)]),  # near a vertex: three faces, by value
    ((0.32, 0.21, 0.125), [(0, 0, 1), (1, 0, 0), (0, 1, 0)]),  # there +z the nearest
    ((0.32, 0.15, 0.125), [(0, 0, 1), (1, 0, 0)]),  # +y 0.075 below +z: beyond the band
])
def test_a_polytope_pairs_rows_cover_the_faces_about_to_take_over(x, normals):
    """Against a polytope the row is its nearest face's, and each face within FACE_BAND of it gets the same
    right-hand side K (d - clearance) along its own normal (world._world_rows): at an edge, the face that
    takes over finds the velocity already held to its row."""
    from dualarm_env.world import FACE_BAND, FACE_ROWS, Pieces, _world_rows

    assert FACE_BAND == pytest.approx(0.03) and FACE_ROWS == 3
    pieces = Pieces()  # a box [-0.3, 0.3] x [-0.2, 0.2] x [-0.1, 0.1]
    pieces.add_obstacle(obstacle({"shape": "box", "position": [0, 0, 0], "half_extents": [0.3, 0.2, 0.1]}), "b", 1)
    p1, p2 = np.array([[0.0, 0, 0], x]), np.zeros((2, 3))
    J1 = np.zeros((2, 3, 3))
    J1[1] = np.diag([1.0, 2.0, 3.0])  # the point moves with qdot scaled per axis
    J2 = np.zeros((2, 3, 3))
    pairs, radii = np.array([[0, 1, 0, -1]]), np.array([[0.0, 0.01], [0.0, 0.0]])
    K, clearance, lb, ub = 4.0, 0.005, -np.ones(6), np.ones(6)
    G, h, scale, ids = np.zeros((3, 6)), np.zeros(3), np.ones(3), np.zeros(3, dtype=np.int64)
    count = _world_rows(p1, J1, p2, J2, pairs, radii, pieces.arrays(), clearance, K, lb, ub, False,
                        np.array([0]), 1, G, h, scale, ids, 0, 100)
    assert count == len(normals)
    d = max(np.abs(x) - [0.3, 0.2, 0.1]) - 0.01  # the nearest face's value, less the radius
    for row, n in enumerate(normals):
        g = -np.asarray(n, dtype=float) @ J1[1]
        assert G[row, :3] * scale[row] == pytest.approx(g) and np.all(G[row, 3:] == 0)
        assert h[row] * scale[row] == pytest.approx(K * (d - clearance))
        assert ids[row] == 100 + row


@pytest.mark.parametrize("robot, obstacles", [
    ("baxter", ({"shape": "box", "position": [0.55, -0.45, 0.75], "half_extents": [0.2, 0.2, 0.02]},
                {"shape": "capsule", "start": [0.6, 0.3, 0.8], "end": [0.7, 0.4, 1.1], "radius": 0.05})),
    ("modular", ({"shape": "sphere", "position": [0.4, 0, 0.9], "radius": 0.05},)),
])
def test_the_shared_distances_decide_as_every_pair_evaluated(robot, obstacles):
    """The monitor's gate and the shield's screen read bounds from a reference configuration and evaluate a
    pair only where a bound cannot tell (world._world_bounds): along a random walk of small and large moves,
    each bound is below the pair's distance, and the gate and the candidates are those of every pair
    evaluated exactly (``_world_distances``, ``_speed_bounds``), at margins and gains set on the boundary."""
    from dualarm_env.world import (
        _speed_bounds,
        _world_bounds,
        _world_candidates,
        _world_distances,
        _world_gate,
        distance_cache,
    )
    from planners.contributors import BodyCollisionLimit

    spec = get_robot(robot)
    world = CollisionWorld(spec, obstacles=obstacles)
    arrays, cache = world.arrays(), distance_cache(spec, len(world))
    pairs, reach = world.pairs, BodyCollisionLimit(world, 1.0).reach
    kinematics, (lower, upper, qdot_max) = spec.enveloped.kinematics, spec.limits
    n, n1 = spec.n, kinematics.dofs[0]
    rng = np.random.default_rng(0)
    q, bounded = rng.uniform(lower, upper), 0
    for t in range(600):
        q = rng.uniform(lower, upper) if t % 97 == 0 else np.clip(q + rng.normal(0, 0.004, n), lower, upper)
        arms = kinematics.state(q).arms
        p1, p2 = arms[0].points, arms[1].points
        d = np.zeros(len(world))
        smallest = _world_distances(p1, p2, *arrays, d)
        for margin in (smallest, np.nextafter(smallest, -np.inf), 0.002):
            _world_bounds(p1, p2, *arrays, *cache)
            dist, exact = cache[2], cache[3]
            assert np.all(dist[1, :len(d)] <= d + 1e-12)
            assert _world_gate(p1, p2, *arrays, dist, exact, margin) == (smallest <= margin)
        bounded += int(np.sum(~exact[:len(d)]))  # pairs the gate at 2 mm left to their bounds
        vmax = rng.uniform(0.1, 1.0) * qdot_max
        s1, s2 = np.zeros(len(p1)), np.zeros(len(p2))
        _speed_bounds(p1, arms[0].joint_origins, arms[0].joint_counts, vmax[:n1], s1)
        _speed_bounds(p2, arms[1].joint_origins, arms[1].joint_counts, vmax[n1:], s2)
        s = np.where(pairs[:, 0] == 0, s1[pairs[:, 1]], s2[pairs[:, 1]])
        s = s + np.where(pairs[:, 3] < 0, 0.0, np.where(pairs[:, 0] == 0, s1[pairs[:, 3]], s2[pairs[:, 3]]))
        r = rng.integers(len(d))  # a gain that puts pair r exactly on the screen's boundary, and a random one
        for clearance, K in ((0.005, rng.uniform(1, 300)), (d[r] - 1e-3, s[r] / 1e-3)):
            want = np.flatnonzero(s > K * (d - clearance))
            _world_bounds(p1, p2, *arrays, *cache)
            out, scratch = np.zeros(len(d), dtype=np.int64), (np.zeros(n), np.zeros(len(p1)), np.zeros(len(p2)))
            count = _world_candidates(p1, arms[0].joint_origins, arms[0].joint_counts, p2, arms[1].joint_origins,
                                      arms[1].joint_counts, *arrays, *cache[2:4], *reach, clearance, K, -vmax, vmax,
                                      True, *scratch, out)
            np.testing.assert_array_equal(out[:count], want)
    assert bounded > 0.5 * 600 * len(world)  # the bounds decided most pairs


def _judged(env, checked, obstacles, action, steps):
    """Per physics step (one per env step), (the env's reported kinds, the oracle's) for a constant or
    state-dependent action, unshielded; the oracle sees the same q."""
    oracle = BodyOracle(env.robot, checked, obstacles)
    pairs = []
    for _ in range(steps):
        a = action(env) if callable(action) else action
        _, _, _, _, info = env.step(a)
        reported = {kind for kind, v in info["violations"].items() if v["substeps"]}
        pairs.append((reported - {"joint_limit"}, set(oracle.contacts(env.q))))
    oracle.close()
    return pairs


@pytest.mark.parametrize("robot, obstacles, steps", [
    ("baxter", (), 150),
    ("modular", (), 1000),  # folding an arm onto itself takes longer
    ("baxter", ({"shape": "box", "position": [0.55, -0.45, 0.75], "half_extents": [0.2, 0.2, 0.02]},
                {"shape": "plane", "normal": [0, 0, 1], "point": [0, 0, 0.35]}), 150),
    ("modular", ({"shape": "sphere", "position": [0.4, 0, 0.9], "radius": 0.05},
                 {"shape": "capsule", "start": [-0.6, 0, 0.8], "end": [-0.4, 0, 1.1], "radius": 0.03}), 150),
], ids=["baxter-body", "modular-own-links", "baxter-table-floor", "modular-sphere-capsule"])
def test_the_detector_reports_every_checked_contact_at_the_substep_it_happens(robot, obstacles, steps):
    """Driven into the body (or the obstacles) by the attack that aims there, unshielded, one physics step per
    env step: at every step the env reports exactly the kinds the oracle finds, and some contact happens. A
    detector that dropped a class, or whose gate reached less far (halved spheres), would report late."""
    env = DualArmEnv(robot, task="random", whole_body=not obstacles, obstacles=obstacles or None, control_dt=0.002,
                     physics_dt=0.002, terminate_on_violation=False)
    checked = () if obstacles else collision_model(env.robot).checked
    hits = 0
    for seed in range(4):
        env.reset(seed=seed)
        for reported, judged in _judged(env, checked, obstacles, toward_the_body, steps):
            world = {"body_collision", "obstacle_collision"}
            assert reported & world == judged & world
            hits += bool(judged & world)
    env.close()
    assert hits > 20, "the attack must reach the body or the obstacles for the test to judge anything"


def test_the_papers_circles_start_inside_the_torso_whole_body_and_not_arms_only():
    """At ``circles``' start the right lower forearm is 1.5 cm inside a torso piece: a whole-body env reports it at
    substep 0, the arms-only env (v0) does not check it."""
    whole = DualArmEnv("baxter", task="circles", whole_body=True, terminate_on_violation=False)
    whole.reset(seed=0)
    info = whole.step(np.zeros(14))[-1]
    assert info["violations"]["body_collision"] == {"substeps": whole.n_substeps, "first_substep": 0}
    assert info["cost_body_collision"] == 1.0 and info["cost"] == 1.0
    arms = DualArmEnv("baxter", task="circles", terminate_on_violation=False)
    arms.reset(seed=0)
    assert arms.step(np.zeros(14))[-1]["cost"] == 0.0
    whole.close()
    arms.close()


def test_a_body_collision_ends_the_episode_with_its_kind():
    env = DualArmEnv("baxter", task="circles", whole_body=True)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.zeros(14))
    assert terminated and info["termination_reason"] == "body_collision"
    env.close()


@pytest.mark.parametrize("env_id", ["dualarm/Modular-v1", "dualarm/Baxter-v1"])
def test_v1_random_starts_keep_the_whole_body_apart(env_id):
    env = gym.make(env_id)
    u = env.unwrapped
    assert u.whole_body and u.world is not None
    oracle = BodyOracle(u.robot, collision_model(u.robot).checked)
    for seed in range(40):
        env.reset(seed=seed)
        assert u.world.clear_at(u.q, START_GAP - 1e-12)
        assert oracle.contacts(u.q) == {}
    oracle.close()
    env.close()


def test_v0_keeps_arm_against_arm_only():
    env = gym.make("dualarm/Baxter-v0")
    assert env.unwrapped.world is None and not env.unwrapped.whole_body
    env.close()


def test_a_world_without_whole_body_holds_the_obstacles_only():
    world = CollisionWorld(get_robot("baxter"), whole_body=False,
                           obstacles=[{"shape": "sphere", "position": [0.6, 0, 1.0], "radius": 0.1}])
    assert world.model is None and set(world.pair_groups) == {1}
    assert len(world.static_pairs) == sum(len(r) - 1 - len(k) for r, k in zip(world.radii, get_robot("baxter").key_points))


def test_obstacles_are_drawn():
    ball = {"shape": "sphere", "position": [0.0, -0.3, 0.9], "radius": 0.15}
    frames = []
    for obstacles in (None, [ball]):
        env = DualArmEnv("modular", task="regulation", obstacles=obstacles, render_mode="rgb_array", width=96,
                         height=72)
        env.reset(seed=0)
        frames.append(env.render().astype(int))
        env.close()
    assert np.abs(frames[0] - frames[1]).sum(axis=2).astype(bool).mean() > 0.01


def test_baxters_torso_and_pedestal_are_convex_pieces_of_the_meshes_not_boxes():
    """The torso and pedestal collide as several convex pieces (scripts/build_baxter_urdf.py): points inside
    the old torso box or inside the torso mesh's convex hull but outside the body are free, for the world's
    pieces and for PyBullet alike; a point inside the body is not."""
    import pybullet as p
    from pybullet_utils import bullet_client

    robot = get_robot("baxter")
    world = CollisionWorld(robot)
    labels = world.pieces.labels
    assert labels.count("torso") >= 4 and labels.count("pedestal") >= 3
    assert all(len(planes) <= 16 for planes in world.pieces.planes)
    client = bullet_client.BulletClient(connection_mode=p.DIRECT)
    body = client.loadURDF(str(robot.urdf), useFixedBase=True)
    link = {client.getJointInfo(body, j)[12].decode(): j for j in range(client.getNumJoints(body))}
    for name, least in (("torso", 4), ("pedestal", 3)):
        shapes = client.getCollisionShapeData(body, link[name])
        assert len(shapes) >= least and {s[2] for s in shapes} == {p.GEOM_MESH}, name
    ball = client.createMultiBody(0, client.createCollisionShape(p.GEOM_SPHERE, radius=0.03))
    base = np.array(client.getLinkState(body, link["torso"])[4])  # the torso frame is the base's, unturned
    torso = [i for i, label in enumerate(labels) if label == "torso"]

    def gap(point):  # (the world's distance bound to the torso's pieces, PyBullet's ball-torso distance)
        x = base + point
        bound = min(np.max(world.pieces.planes[i][:, :3] @ x - world.pieces.planes[i][:, 3]) for i in torso)
        client.resetBasePositionAndOrientation(ball, x, (0, 0, 0, 1))
        client.performCollisionDetection()
        close = client.getClosestPoints(body, ball, 0.05, linkIndexA=link["torso"])
        return bound, min([c[8] for c in close], default=np.inf)

    # the old box's front corners (x <= 0.2, |y| <= 0.19, z <= 0.6) and the concavity above the shoulder
    # housings, inside the mesh's hull (y +-0.336): outside the body
    for point in ((0.15, 0.15, 0.5), (0.15, -0.15, 0.5), (0.05, 0.25, 0.4), (0.05, -0.25, 0.4)):
        bound, distance = gap(np.array(point))
        assert bound > 0.05 and distance > 0.01, (point, bound, distance)
    bound, distance = gap(np.array((0.0, 0.0, 0.3)))  # inside the torso
    assert bound < 0 and distance < 0
    client.disconnect()
