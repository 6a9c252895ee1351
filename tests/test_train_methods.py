"""train.methods: a method's one identity (``Method``: run folder tag and evaluation group label) and the
training wrappers beside the shield."""

import dataclasses

import numpy as np
import pytest

from train.methods import Method, method_tag

# (config, run folder tag, evaluation group): the first block as docs/results/rl_benchmark.json names its
# groups and run folders, the rest written out by hand for the combinations it lacks
NAMES = [
    ({"algo": "bc", "shield": "none"}, "none", "bc / shield none"),
    ({"algo": "ppo", "shield": "none"}, "none", "ppo / shield none"),
    ({"algo": "ppo", "shield": "none", "constraint": "lagrangian"}, "none-lagrangian", "ppo / shield none / lagrangian"),
    ({"algo": "ppo", "shield": "none", "constraint": "lagrangian", "max_tracking_error": 0.3}, "none-lagrangian-end0.3",
     "ppo / shield none / lagrangian / ends at error > 0.3 m"),
    ({"algo": "ppo", "shield": "none", "constraint": "penalty"}, "none-penalty", "ppo / shield none / penalty"),
    ({"algo": "ppo", "shield": "none", "constraint": "penalty", "max_tracking_error": 0.3}, "none-penalty-end0.3",
     "ppo / shield none / penalty / ends at error > 0.3 m"),
    ({"algo": "ppo", "shield": "rnn"}, "rnn", "ppo / shield rnn"),
    ({"algo": "ppo", "shield": "rnn", "max_tracking_error": 0.3}, "rnn-end0.3", "ppo / shield rnn / ends at error > 0.3 m"),
    ({"algo": "ppo", "shield": "rnn", "residual": True}, "rnn-residual", "ppo / shield rnn / residual"),
    ({"algo": "ppo", "shield": "rnn", "residual": True, "residual_scale": 0.1}, "rnn-residual0.1",
     "ppo / shield rnn / residual x0.1"),
    ({"algo": "ppo", "shield": "rnn", "pretrain": "bc"}, "rnn-bc", "ppo+bc / shield rnn"),
    ({"algo": "sac", "shield": "none"}, "none", "sac / shield none"),
    ({"algo": "sac", "shield": "none", "constraint": "lagrangian"}, "none-lagrangian", "sac / shield none / lagrangian"),
    ({"algo": "sac", "shield": "rnn"}, "rnn", "sac / shield rnn"),
    ({"algo": "sac", "shield": "rnn", "max_tracking_error": 0.3}, "rnn-end0.3", "sac / shield rnn / ends at error > 0.3 m"),
    # beyond the benchmark
    ({"algo": "ppo", "shield": "rnn", "residual": True, "residual_scale": 0.1, "action_penalty": 0.1},
     "rnn-residual0.1-actpen0.1", "ppo / shield rnn / residual x0.1 / action penalty 0.1"),
    ({"algo": "sac", "shield": "qp", "constraint": "penalty", "residual": True, "action_penalty": 0.05,
      "max_tracking_error": 0.25}, "qp-penalty-residual-actpen0.05-end0.25",
     "sac / shield qp / penalty / residual / action penalty 0.05 / ends at error > 0.25 m"),
    ({"algo": "ppo", "shield": "daqp", "constraint": "lagrangian", "pretrain": "bc", "max_tracking_error": 1},
     "daqp-lagrangian-end1-bc", "ppo+bc / shield daqp / lagrangian / ends at error > 1 m"),
    ({"algo": "ppo", "shield": "rnn", "residual": False, "residual_scale": 0.1, "action_penalty": 0.0,
      "max_tracking_error": None, "pretrain": None, "constraint": "none"}, "rnn", "ppo / shield rnn"),
    ({"algo": "sac", "shield": "jmpi", "residual": True, "residual_scale": 1.0}, "jmpi-residual", "sac / shield jmpi / residual"),
]


@pytest.mark.parametrize("cfg, tag, label", NAMES, ids=[t + "|" + c["algo"] for c, t, _ in NAMES])
def test_method_tag_and_label_are_the_run_folder_and_group_names(cfg, tag, label):
    method = Method.of(cfg)
    assert method.tag == tag == method_tag(cfg)
    assert method.label == label


def test_method_of_a_resolved_config_ignores_the_other_keys_and_is_a_frozen_value(tmp_path):
    from train.core import resolve_config

    cfg = resolve_config({"algo": "sac", "shield": "rnn", "max_tracking_error": 0.3, "log_dir": str(tmp_path)})
    method = Method.of(cfg)
    assert method == Method(algo="sac", shield="rnn", max_tracking_error=0.3)
    assert Method.of({**cfg, "seed": 9, "env": "dualarm/Baxter-v0"}) == method and hash(method) == hash(Method.of(cfg))
    assert Method.of({"shield": None}).tag == "none"
    with pytest.raises(dataclasses.FrozenInstanceError):
        method.shield = "qp"


@pytest.mark.parametrize("algo", ["ppo", "sac", "bc"])
@pytest.mark.parametrize("shield", ["none", "rnn", "qp"])
@pytest.mark.parametrize("rest", [{}, {"constraint": "lagrangian", "max_tracking_error": 0.3},
                                  {"residual": True, "residual_scale": 0.1, "action_penalty": 0.01},
                                  {"residual": True, "pretrain": "bc", "constraint": "penalty"}])
def test_a_label_reads_back_as_its_method_and_other_text_is_refused(algo, shield, rest):
    """``Method.from_label`` inverts ``label`` (how a file whose records name their method by label only is
    read); a text no method labels is a ValueError, not a guess."""
    method = Method(algo, shield, **rest)
    assert Method.from_label(method.label) == method
    for text in ("planner rnn", f"{method.label} / variant 2", method.label.replace(" / shield ", " / ")):
        with pytest.raises(ValueError, match="not a method's label"):
            Method.from_label(text)


def test_a_shield_alias_is_its_solvers_method():
    """``canonical``: "daqp" is the registered solver "qp" (one entry of the solver registry), so both
    runs are one method; what does not act (a residual scale without the residual) takes its default; the
    run folder's tag keeps the name the run was trained with."""
    from planners.solver_registry import SOLVER_ALIASES

    assert SOLVER_ALIASES["daqp"] == "qp"
    old, new = Method("ppo", "daqp"), Method("ppo", "qp")
    assert old != new and old.canonical() == new.canonical() == new and old.tag == "daqp"
    assert Method(residual_scale=0.1).canonical() == Method() and Method(shield="rnn").shielded
    assert not Method().shielded


def _one_env(transforms, residual_scale=None, **env_kwargs):
    """A TrainingVecEnv of one Modular-v0 env (a SyncVectorEnv) with ``transforms``."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from train.core import EnvFactory
    from train.vec_env import TrainingVecEnv
    from train.vec_transforms import Residual

    vector = SyncVectorEnv([EnvFactory([], "dualarm/Modular-v0", env_kwargs)], autoreset_mode=AutoresetMode.DISABLED)
    residual = None if residual_scale is None else Residual(vector, residual_scale)
    return TrainingVecEnv(vector, transforms, residual)


def test_penalty_changes_the_reward_by_exactly_cost_weight_times_cost():
    import gymnasium as gym

    from train.vec_transforms import CostPenalty

    plain = gym.make("dualarm/Modular-v0", task="tracking", terminate_on_violation=False)
    shaped = _one_env([CostPenalty(2.5)], task="tracking", terminate_on_violation=False)
    plain.reset(seed=0)
    shaped.seed(0)
    shaped.reset()
    action = np.zeros(plain.action_space.shape)
    action[3] = 1.0  # arm 1's last joint into its limit: costs come
    costly = 0
    for _ in range(40):
        _, r0, *_, info0 = plain.step(action)
        _, r1, _, (info1,) = shaped.step(action[None].astype(np.float32))
        expected = np.float32(r0 - 2.5 * info0["cost"])
        assert r1[0] == expected and info1["task_reward"] == r0
        costly += info0["cost"] > 0
    assert costly > 5
    with pytest.raises(ValueError, match="cost_weight"):
        CostPenalty(-1.0)


def _transform_names(venv) -> list[str]:
    """The training transforms of a vec env (in VecNormalize or not), in the order they apply."""
    return [type(t).__name__ for t in getattr(venv, "venv", venv).transforms]


def test_action_penalty_charges_the_policys_own_action_in_training_only():
    """reward - weight * mean(a^2) of the correction (not of the planner's command); the training envs carry
    it, the evaluation env and the evaluation's group do not confuse it with the unpenalised residual."""
    import gymnasium as gym

    from train.core import _vec_env
    from train.methods import ResidualOnExpert, method_tag
    from train.resolved import resolve
    from train.vec_transforms import ActionPenalty

    plain = ResidualOnExpert(gym.make("dualarm/Modular-v0"), scale=0.1)
    charged = _one_env([ActionPenalty(0.5)], residual_scale=0.1)
    plain.reset(seed=5)
    charged.seed(5)
    charged.reset()
    action = np.linspace(-0.8, 0.6, plain.action_space.shape[0]).astype(np.float32)
    for _ in range(5):
        _, r0, *_ = plain.step(action)
        _, r1, _, (info,) = charged.step(action[None])
        assert r1[0] == np.float32(r0 - 0.5 * float(np.mean(np.square(action))))
        assert info["task_reward"] == r0
    with pytest.raises(ValueError, match="action_penalty"):
        ActionPenalty(-0.1)

    cfg = resolve({"algo": "ppo", "shield": "rnn", "residual": True, "residual_scale": 0.1,
                   "action_penalty": 0.1})
    assert "ActionPenalty" in _transform_names(_vec_env(cfg, 1, training=True))
    assert "ActionPenalty" not in _transform_names(_vec_env(cfg, 1, training=False))
    unpenalised = cfg.replace(action_penalty=0.0)
    assert method_tag(cfg) != method_tag(unpenalised) and Method.of(cfg).label != Method.of(unpenalised).label


def test_end_on_divergence_ends_training_episodes_far_off_target_only():
    """A policy that drives the hands away: the transformed env ends the episode at the first step whose
    summed error exceeds the bound (reason "tracking", no cost), the plain env runs on; only training envs
    have it."""
    import gymnasium as gym

    from train.core import _vec_env
    from train.methods import method_tag
    from train.resolved import resolve
    from train.vec_transforms import EndOnDivergence

    plain = gym.make("dualarm/Modular-v0", shield="rnn")
    ended = _one_env([EndOnDivergence(0.15)], shield="rnn")
    plain.reset(seed=1)
    ended.seed(1)
    ended.reset()
    action = np.full(plain.action_space.shape, 0.6, dtype=np.float32)
    for step in range(250):
        _, r0, term0, _, info0 = plain.step(action)
        _, r1, done, (info1,) = ended.step(action[None])
        assert r1[0] == np.float32(r0) and not term0
        if np.sum(info0["tracking_error"]) > 0.15:
            assert done[0] and info1["termination_reason"] == "tracking" and info1["cost"] == 0.0
            assert not info1["TimeLimit.truncated"] and "terminal_observation" in info1
            break
        assert not done[0]
    else:
        raise AssertionError("the hands never left their targets by 0.15 m")
    assert step > 0
    with pytest.raises(ValueError, match="max_tracking_error"):
        EndOnDivergence(0.0)

    cfg = resolve({"algo": "ppo", "shield": "rnn", "max_tracking_error": 0.3})
    assert "EndOnDivergence" in _transform_names(_vec_env(cfg, 1, training=True))
    assert "EndOnDivergence" not in _transform_names(_vec_env(cfg, 1, training=False))
    assert method_tag(cfg) == "rnn-end0.3" and Method.of(cfg).label != cfg.replace(max_tracking_error=None).method.label


def test_residual_at_zero_correction_reproduces_the_expert():
    import gymnasium as gym

    from planners import ExpertPolicy
    from train.methods import ResidualOnExpert

    residual = ResidualOnExpert(gym.make("dualarm/Baxter-v0"))
    plain = gym.make("dualarm/Baxter-v0")
    expert = ExpertPolicy(plain)
    obs_r, _ = residual.reset(seed=4)
    obs_p, _ = plain.reset(seed=4)
    for _ in range(30):
        action, _ = expert.predict(obs_p)
        obs_p, r_p, *_ = plain.step(action)
        obs_r, r_r, *_, info = residual.step(np.zeros(residual.action_space.shape))
        np.testing.assert_array_equal(info["action_expert"], action)
        np.testing.assert_array_equal(obs_r, obs_p)
        assert r_r == r_p


def test_residual_scale_multiplies_the_policys_part_only():
    """planner + scale * a: the env (without shield, unclipped here) receives exactly that command."""
    import gymnasium as gym

    from train.methods import ResidualOnExpert

    received = []

    class Recorder(gym.Wrapper):
        def step(self, action):
            received.append(np.array(action))
            return self.env.step(action)

    env = ResidualOnExpert(Recorder(gym.make("dualarm/Modular-v0")), scale=0.1)
    env.reset(seed=3)
    policy = np.linspace(-1, 1, env.action_space.shape[0]).astype(np.float32)
    for _ in range(5):
        *_, info = env.step(policy)
        expected = np.clip(info["action_expert"] + 0.1 * policy, -1, 1)
        np.testing.assert_allclose(received[-1], expected, atol=1e-7)
        assert not np.allclose(received[-1], info["action_expert"] + policy)
    with pytest.raises(ValueError, match="residual_scale"):
        ResidualOnExpert(gym.make("dualarm/Modular-v0"), scale=1.5)


