"""The batched vector env (dualarm_env/vector.py, batch.py, planners/batch_shield.py) against DualArmEnvs.

The oracle is Gymnasium's SyncVectorEnv of DualArmEnvs (``SyncDualArmVectorEnv``) with the same seeds,
actions and autoreset mode, each DualArmEnv's shield asked in Python at every substep (``InPython``: its
``Shield.filter``, not the compiled batch): every observation, reward, termination, truncation and info
value of every sub-env must agree to 1e-6 (in practice they are bit-identical), including the steps where
PyBullet decides a contact and where the RNN falls back to the exact projection.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import dualarm_env
from dualarm_env.vector import DualArmVectorEnv, SyncDualArmVectorEnv, make_vector_env
from planners.attacks import ATTACKS

ROBOTS = ("modular", "baxter")
TOL = 1e-6


def _flat(info, prefix=""):
    out = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}/"))
        else:
            out[prefix + key] = value
    return out


def _mask_of(flat, key):
    head, _, tail = key.rpartition("/")
    return flat.get(f"{head}/_{tail}" if head else f"_{tail}")


def assert_same_info(got, want, where):
    """Every key of ``want`` (a SyncVectorEnv's info) is in ``got`` with the same mask and, where the mask
    is set, the same values (objects equal, numbers within TOL)."""
    got, want = _flat(got), _flat(want)
    for key, value in want.items():
        if key.rpartition("/")[2].startswith("_") or key == "final_obs":
            continue
        if key.endswith("TimeLimit.truncated"):  # rl-zoo3's patched TimeLimit, once a test imported rl_zoo3
            continue
        assert key in got, f"{where}: info key {key!r} missing"
        mask = _mask_of(want, key)
        np.testing.assert_array_equal(_mask_of(got, key), mask, err_msg=f"{where}: mask of {key!r}")
        a, b = np.asarray(got[key])[mask], np.asarray(value)[mask]
        if b.dtype == object:
            assert list(a) == list(b), f"{where}: {key!r} {a} != {b}"
        else:
            np.testing.assert_allclose(a.astype(float), b.astype(float), rtol=0, atol=TOL, err_msg=f"{where}: {key!r}")
    extra = {k for k in got if not k.rpartition("/")[2].startswith("_")} - {k for k in want
                                                                          if not k.endswith("TimeLimit.truncated")}
    assert not extra, f"{where}: info keys a DualArmEnv does not give: {sorted(extra)}"


class InPython:
    """A filter without a compiled batch: the env asks it in Python at every substep (stepping.PythonFilters)."""

    def __init__(self, inner):
        self.inner = inner

    def reset(self, state):
        self.inner.reset(state)

    def filter(self, state, qdot):
        return self.inner.filter(state, qdot)


def in_python(vector_env):
    """Every DualArmEnv of a SyncVectorEnv filtered in Python by its own shield."""
    for env in vector_env.envs:
        if env.unwrapped.shield is not None:
            env.unwrapped.shield = InPython(env.unwrapped.shield)
    return vector_env


def rollout_against_envs(robot, shield, terminate, attack, steps, num_envs=8, seed=5, max_episode_steps=60,
                         autoreset_mode=AutoresetMode.SAME_STEP, **kwargs):
    """Step the batched env beside DualArmEnvs under ``attack`` (computed on the DualArmEnvs), compare
    everything, and return what happened (episode ends, costs, shield activity, contact queries)."""
    env_kwargs = {"robot": robot, "shield": shield, "terminate_on_violation": terminate, **kwargs}
    vec = make_vector_env(num_envs, max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode, **env_kwargs)
    ref = in_python(SyncDualArmVectorEnv(num_envs, max_episode_steps, autoreset_mode, env_kwargs))
    assert isinstance(vec, DualArmVectorEnv)
    obs, info = vec.reset(seed=seed)
    ref_obs, ref_info = ref.reset(seed=seed)
    np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=TOL)
    assert_same_info(info, ref_info, "reset")
    for env in ref.envs:
        env.action_space.seed(seed)
    seen = {"ends": 0, "cost": 0.0, "active": 0, "fallbacks": 0}
    for t in range(steps):
        actions = np.stack([ATTACKS[attack](env) for env in ref.envs])
        got, want = vec.step(actions), ref.step(actions)
        for name, a, b in zip(("obs", "reward"), got[:2], want[:2]):
            np.testing.assert_allclose(a, b, rtol=0, atol=TOL, err_msg=f"step {t}: {name}")
        np.testing.assert_array_equal(got[2], want[2], err_msg=f"step {t}: terminated")
        # where an episode terminates at its time limit, rl-zoo3's TimeLimit patch (present once a test imported
        # rl_zoo3) reports truncated=False and Gymnasium's True: truncation is compared where nothing terminated
        np.testing.assert_array_equal(got[3] & ~got[2], want[3] & ~want[2], err_msg=f"step {t}: truncated")
        assert_same_info(got[4], want[4], f"step {t}")
        if "final_info" in want[4]:
            assert_same_info(got[4]["final_info"], want[4]["final_info"], f"step {t} final_info")
            for i in np.flatnonzero(want[4]["_final_obs"]):
                np.testing.assert_allclose(got[4]["final_obs"][i], want[4]["final_obs"][i], rtol=0, atol=TOL)
        ended = want[2] | want[3]
        seen["ends"] += int(np.sum(ended))
        if autoreset_mode == AutoresetMode.DISABLED and ended.any():  # the user resets the ended sub-envs
            got_reset, want_reset = vec.reset(options={"reset_mask": ended}), ref.reset(options={"reset_mask": ended})
            np.testing.assert_allclose(got_reset[0], want_reset[0], rtol=0, atol=TOL)
            assert_same_info(got_reset[1], want_reset[1], f"step {t} masked reset")
        step_info = want[4].get("final_info", {})  # the ending sub-envs' step info (SAME_STEP)
        for source in (want[4], step_info):
            mask = source.get("_cost", np.zeros(num_envs, dtype=bool))
            seen["cost"] += float(np.sum(np.asarray(source.get("cost", np.zeros(num_envs)))[mask]))
            if shield is not None and "shield_active" in source:
                mask = source["_shield_active"]
                seen["active"] += int(np.sum(source["shield_active"][mask]))
                seen["fallbacks"] += int(np.sum(source["shield_fallbacks"][mask]))
    seen["contact_queries"] = vec.contact_queries
    seen["exact_solves"] = 0 if vec.filter is None else vec.filter.exact_solves
    vec.close()
    ref.close()
    return seen


# the default set: every robot, shielded and not, ending and costing, the whole body checked (v1); the full
# grid is in the slow set
@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("shield", [None, "rnn"])
@pytest.mark.parametrize("terminate", [True, False])
@pytest.mark.parametrize("attack", ["random", "alternating"])
def test_batched_env_gives_what_dual_arm_envs_give(robot, shield, terminate, attack):
    seen = rollout_against_envs(robot, shield, terminate, attack, steps=70, whole_body=True)
    assert seen["ends"] > 0  # autoresets compared too (the time limit is 60 steps)
    if shield is None and attack == "alternating":
        assert seen["cost"] > 0  # the attack does violate without the shield: the detectors were compared
    if shield is not None:
        assert seen["active"] > 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_arm_against_arm_only_gives_what_dual_arm_envs_give(robot):
    """The v0 ids' collision model (no world pairs)."""
    seen = rollout_against_envs(robot, "rnn", False, "alternating", steps=70)
    assert seen["active"] > 0


@pytest.mark.parametrize("robot, obstacles, mode", [
    ("modular", [{"shape": "sphere", "position": [0.4, 0, 0.9], "radius": 0.05}], "kinematic"),
    ("baxter", [{"shape": "box", "position": [0.55, -0.45, 0.75], "half_extents": [0.2, 0.2, 0.02]},
                {"shape": "plane", "normal": [0, 0, 1], "point": [0, 0, 0.35]}], "dynamic"),
])
@pytest.mark.parametrize("shield", [None, "rnn"])
def test_obstacles_and_the_body_give_what_dual_arm_envs_give(robot, obstacles, mode, shield):
    """Driven at the body and the obstacles: unshielded every sub-env ends on a body or obstacle contact
    that the batched env reports at the same substep; shielded none does."""
    seen = rollout_against_envs(robot, shield, True, "toward_the_body", steps=40, num_envs=4, whole_body=True,
                                obstacles=obstacles, mode=mode)
    if shield is None:
        assert seen["ends"] > 0 and seen["contact_queries"] > 0
    else:
        assert seen["ends"] == 0 and seen["cost"] == 0


def test_contact_queries_and_fallbacks_are_compared():
    """Baxter unshielded under the attack asks PyBullet (covering spheres overlap) and the shielded RNN
    falls back to the exact projection: both rare paths ran and agreed."""
    seen = rollout_against_envs("baxter", None, False, "toward_other_arm", steps=40)
    assert seen["contact_queries"] > 0 and seen["cost"] > 0
    seen = rollout_against_envs("baxter", "rnn", False, "alternating", steps=120)
    assert seen["fallbacks"] > 0 and seen["exact_solves"] == seen["fallbacks"]


def test_an_exact_backend_runs_its_solves_in_python():
    seen = rollout_against_envs("baxter", "qp", True, "toward_other_arm", steps=40)
    assert seen["exact_solves"] > 0 and seen["fallbacks"] == 0 and seen["active"] > 0


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED])
def test_other_autoreset_modes_match_sync_vector_env(mode):
    seen = rollout_against_envs("modular", "rnn", True, "chattering", steps=80, autoreset_mode=mode,
                                max_episode_steps=25, task="random_within_reach")
    assert seen["ends"] > 0


# dynamic mode: PyBullet's motors between the compiled phases (each sub-env's own client, as each DualArmEnv's)
@pytest.mark.parametrize("physics", ["pybullet", "mujoco"])
@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("shield", [None, "rnn"])
def test_dynamic_mode_gives_what_dual_arm_envs_give(robot, shield, physics):
    if physics == "mujoco":
        pytest.importorskip("mujoco")
    seen = rollout_against_envs(robot, shield, False, "alternating", steps=45, num_envs=4, max_episode_steps=30,
                                mode="dynamic", physics=physics)
    assert seen["ends"] > 0
    if shield is None:
        assert seen["cost"] > 0 and (robot == "modular" or seen["contact_queries"] > 0)
    else:
        assert seen["active"] > 0 and seen["cost"] == 0
        if robot == "baxter":  # the RNN's fallbacks to the exact projection ran (and the reach after them)
            assert seen["fallbacks"] > 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_mujoco_contact_queries_give_what_dual_arm_envs_give(robot):
    """Kinematic mode on MuJoCo: the batched env asks each sub-env's MjData where DualArmEnv asks its own."""
    pytest.importorskip("mujoco")
    seen = rollout_against_envs(robot, None, True, "away_from_middle", steps=40, num_envs=4, max_episode_steps=30,
                                physics="mujoco", whole_body=True)
    assert seen["ends"] > 0 and seen["cost"] > 0 and (robot == "modular" or seen["contact_queries"] > 0)


def test_dynamic_mode_ends_episodes_on_violation_as_dual_arm_envs_do():
    seen = rollout_against_envs("modular", None, True, "away_from_middle", steps=30, num_envs=3, mode="dynamic",
                                physics_dt=0.004)
    assert seen["ends"] > 0 and seen["cost"] > 0


def test_odd_rates_and_a_scenario_task():
    rollout_against_envs("modular", "rnn", False, "alternating", steps=40, control_dt=0.015, physics_dt=0.005,
                         task=next(iter(dualarm_env.get_robot("modular").scenarios)))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("shield", [None, "rnn", "qp"])
@pytest.mark.parametrize("terminate", [True, False])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_batched_env_gives_what_dual_arm_envs_give_everywhere(robot, shield, terminate, attack):
    rollout_against_envs(robot, shield, terminate, attack, steps=500, max_episode_steps=250, whole_body=True)


@pytest.mark.slow
@pytest.mark.parametrize("physics", ["pybullet", "mujoco"])
@pytest.mark.parametrize("robot", ROBOTS)
@pytest.mark.parametrize("shield", [None, "rnn", "qp"])
@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_dynamic_mode_gives_what_dual_arm_envs_give_everywhere(robot, shield, attack, physics):
    """Every attack, both engines: the batched env's sub-envs get what DualArmEnvs get, so the single env's
    attack tests (tests/test_shield_attack.py) hold for them."""
    if physics == "mujoco":
        pytest.importorskip("mujoco")
    rollout_against_envs(robot, shield, False, attack, steps=200, num_envs=4, max_episode_steps=120, mode="dynamic",
                         physics=physics)


# --- made the standard way -----------------------------------------------------------------------
@pytest.mark.parametrize("env_id", dualarm_env.ENV_IDS)
def test_make_vec_returns_the_batched_env_for_every_id(env_id):
    for mode in ("vector_entry_point", None):
        env = gym.make_vec(env_id, num_envs=3, vectorization_mode=mode, shield="rnn")
        assert isinstance(env, DualArmVectorEnv) and env.num_envs == 3
        assert env.max_episode_steps == gym.spec(env_id).max_episode_steps
        assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        obs, _ = env.reset(seed=0)
        assert obs.shape == (3, *env.single_observation_space.shape) and env.observation_space.contains(obs)
        env.step(env.action_space.sample())
        env.close()
        env.close()  # twice is fine


def test_dynamic_mode_is_compiled_with_a_client_per_sub_env():
    env = gym.make_vec("dualarm/Modular-v1", num_envs=3, vectorization_mode="vector_entry_point", mode="dynamic",
                       shield="rnn")
    assert isinstance(env, DualArmVectorEnv) and env.compiled and env.dynamic and env.filter is not None
    sims = env.engine.sims
    assert len({sim.client._client for sim in sims}) == 3 and all(sim.dynamic for sim in sims)
    env.reset(seed=0)
    obs, *_, info = env.step(np.zeros((3, 8)))
    assert obs.shape == (3, env.single_observation_space.shape[0]) and "shield_active" in info
    env.close()


def test_a_filter_without_a_compiled_batch_runs_dual_arm_envs():
    from planners import Shield

    robot = dualarm_env.get_robot("modular")
    with pytest.warns(UserWarning, match=r"Shield cannot be compiled .* falls back to SyncDualArmVectorEnv"):
        env = make_vector_env(1, robot="modular", shield=Shield(robot, deadline=1e-3))
    assert isinstance(env, SyncDualArmVectorEnv)
    env.reset(seed=0)
    env.step(np.zeros((1, 8)))
    env.close()


class HalfSpeed:
    """An ActionFilter (filters.py) without ``batched``."""

    def reset(self, state):
        pass

    def filter(self, state, qdot):
        return qdot / 2, {}


def test_a_filter_without_batched_warns_naming_its_type_and_the_compiled_env_does_not():
    with pytest.warns(UserWarning, match=r"HalfSpeed has no batched\(\).* falls back"):
        env = make_vector_env(1, robot="modular", shield=HalfSpeed())
    assert isinstance(env, SyncDualArmVectorEnv)
    env.close()
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*falls back", category=UserWarning)
        for shield in (None, "rnn"):
            make_vector_env(1, robot="modular", shield=shield).close()


class Halving:
    """A wrapper around a shield that hands on every attribute (``batched`` too) and halves its output."""

    def __init__(self, shield):
        self.shield, self.calls = shield, 0

    def __getattr__(self, name):
        return getattr(self.__dict__["shield"], name)

    def reset(self, state):
        self.shield.reset(state)

    def filter(self, state, qdot):
        self.calls += 1
        out, info = self.shield.filter(state, qdot)
        return 0.5 * out, {**info, "correction": None}


def test_a_wrapper_handing_on_a_shields_batched_has_its_own_filter_run():
    """The wrapper's ``batched`` is its shield's: compiled, the wrapper's ``filter`` would be skipped. The env
    asks it in Python at every substep, and the vector env falls back to DualArmEnvs, naming it."""
    env = gym.make("dualarm/Modular-v1", shield="rnn")
    u = env.unwrapped
    wrapper = u.shield = Halving(u.shield)
    env.reset(seed=0)
    q = u.q
    _, _, _, _, info = env.step(np.full(8, 0.1))
    assert wrapper.calls == u.n_substeps
    np.testing.assert_allclose(u.q - q, info["action_safe"] * u.qdot_max * u.control_dt, atol=1e-9)
    assert np.all(np.abs(info["action_safe"]) <= 0.5 * np.abs(info["action_nominal"]) + 1e-6)
    env.close()
    with pytest.warns(UserWarning, match="Halving"):
        vec = make_vector_env(1, robot="modular", shield=Halving(dualarm_env.filters.resolve_filter(
            "rnn", dualarm_env.get_robot("modular"), 0.002)))
    assert isinstance(vec, SyncDualArmVectorEnv)
    vec.close()


# --- bad input -------------------------------------------------------------------------------------
def test_bad_actions_name_the_sub_env():
    env = make_vector_env(4, robot="modular", shield="rnn")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((4, 8)))
    env.reset(seed=0)
    actions = np.zeros((4, 8))
    actions[2, 5] = np.nan
    with pytest.raises(ValueError, match="sub-env 2"):
        env.step(actions)
    with pytest.raises(ValueError, match=r"shape \(4, 8\)"):
        env.step(np.zeros((3, 8)))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.ones(3, dtype=bool)})
    env.close()
    env = make_vector_env(2, robot="modular", max_episode_steps=1, autoreset_mode="Disabled")
    env.reset(seed=0)
    env.step(np.zeros((2, 8)))
    with pytest.raises(RuntimeError, match=r"sub-envs \[0, 1\] have ended"):
        env.step(np.zeros((2, 8)))
    env.reset(options={"reset_mask": np.array([True, True])})
    env.step(np.zeros((2, 8)))
    env.close()
    with pytest.raises(RuntimeError, match="closed"):
        env.step(np.zeros((2, 8)))


@pytest.mark.parametrize("kwargs, match", [({"num_envs": 0}, "num_envs"), ({"autoreset_mode": "later"}, "autoreset_mode"),
                                           ({"max_episode_steps": 0}, "max_episode_steps"),
                                           ({"shield": "nope"}, "shield"), ({"mode": "fast"}, "mode")])
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_vector_env(**{"num_envs": 2, "robot": "modular", **kwargs})


def test_a_shared_filter_object_is_refused_for_several_sub_envs():
    from planners import Shield

    with pytest.raises(ValueError, match="own filter"):
        make_vector_env(2, robot="modular", shield=Shield(dualarm_env.get_robot("modular"), deadline=1e-3))


def test_a_violation_stays_in_its_sub_env():
    """Sub-env 2 is driven into its joint limits (costed, not ended); the others stand still untouched."""
    env = make_vector_env(4, robot="baxter", terminate_on_violation=False)
    env.reset(seed=1)
    q0 = env.state.q.copy()
    lower, upper, _ = env.robot.limits
    actions = np.zeros((4, env.robot.n))
    others = [0, 1, 3]
    for _ in range(60):
        actions[2] = np.where(env.state.q[2] >= (lower + upper) / 2, 1.0, -1.0)
        _, _, terminated, _, info = env.step(actions)
        assert not terminated.any()
        assert np.all(info["cost"][others] == 0)
        assert np.all(info["violations"]["joint_limit"]["substeps"][others] == 0)
    assert info["cost_joint_limit"][2] == 1.0
    np.testing.assert_array_equal(env.state.q[others], q0[others])
    env.close()


@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_render_gives_one_frame_per_sub_env_and_changes_nothing(mode):
    kwargs = {"robot": "modular", "mode": mode, "render_mode": "rgb_array", "width": 64, "height": 48}
    env, ref = make_vector_env(2, **kwargs), SyncDualArmVectorEnv(2, None, AutoresetMode.NEXT_STEP, kwargs)
    env.reset(seed=0)
    ref.reset(seed=0)
    actions = np.full((2, 8), 0.7)
    for _ in range(3):
        frames = env.render()
        assert len(frames) == 2 and all(f.shape == (48, 64, 3) and f.dtype == np.uint8 for f in frames)
        np.testing.assert_allclose(env.step(actions)[0], ref.step(actions)[0], rtol=0, atol=TOL)
    env.close()
    ref.close()


@pytest.mark.parametrize("attack", sorted(ATTACKS))
def test_vector_attack_gives_each_sub_env_what_its_dual_arm_env_gets(attack):
    """``planners.attacks.vector_attack`` on the batched env computes the attack of each sub-env's state,
    as it does on DualArmEnvs (random: the action space's generator)."""
    from planners.attacks import vector_attack

    kwargs = {"robot": "baxter", "terminate_on_violation": False}
    vec, ref = make_vector_env(3, **kwargs), SyncDualArmVectorEnv(3, None, AutoresetMode.NEXT_STEP, kwargs)
    vec.reset(seed=2)
    ref.reset(seed=2)
    for t in range(20):
        got, want = vector_attack(vec, attack), vector_attack(ref, attack)
        if attack == "random":  # a generator per DualArmEnv there, the action space's for the batched env
            assert got.shape == want.shape and np.all(np.abs(got) <= 1) and not np.array_equal(got[0], got[1])
            got = want
        np.testing.assert_array_equal(got, want, err_msg=f"step {t}")
        vec.step(got)
        ref.step(want)
    with pytest.raises(ValueError, match="attack must be one of"):
        vector_attack(vec, "tickle")
    vec.close()
    ref.close()
