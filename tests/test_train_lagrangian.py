"""train.lagrangian: PPO- and SAC-Lagrangian (a cost critic and a multiplier toward the cost limit)."""


import numpy as np
import pytest

pytest.importorskip("stable_baselines3")


def test_lagrange_multiplier_rises_above_the_limit_and_falls_to_zero_below():
    """Adam on -lambda (J_c - d): about lr per step whatever the size of the excess, clipped at zero."""
    from train.lagrangian import LagrangeMultiplier

    lam = LagrangeMultiplier(cost_limit=5.0, lr=0.1, init=0.0)
    values = [lam.update(9.0) for _ in range(10)]  # episode cost 9 > 5: lr a step
    np.testing.assert_allclose(values, 0.1 * np.arange(1, 11), rtol=1e-4)
    values = [lam.update(1.0) for _ in range(60)]  # 1 < 5: down once Adam's momentum turns, then held at 0
    assert max(values) < 1.2 and values[-1] == 0.0
    assert all(v == 0.0 for v in values[values.index(0.0):])
    spiked = LagrangeMultiplier(cost_limit=5.0, lr=0.1, init=0.0)
    assert spiked.update(500.0) == pytest.approx(0.1)  # not 0.1 * 495: the step does not scale with the excess
    with pytest.raises(ValueError, match="cost_limit"):
        LagrangeMultiplier(cost_limit=-1.0)


def test_lagrange_multiplier_and_its_adam_state_survive_save_and_load(tmp_path):
    """A resumed run's multiplier goes on as the uninterrupted one would (value and Adam moments)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from train.lagrangian import PPOLagrangian

    env = DummyVecEnv([lambda: gym.make("dualarm/Modular-v0", terminate_on_violation=False, max_episode_steps=32)])
    model = PPOLagrangian("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, lambda_init=0.0)
    for cost in (10.0, 10.0, 0.2):
        model.multiplier.update(cost)
    model.save(tmp_path / "model.zip")
    loaded = PPOLagrangian.load(tmp_path / "model.zip", env=env)
    assert loaded.multiplier.value == model.multiplier.value > 0
    assert loaded.multiplier.update(0.2) == pytest.approx(model.multiplier.update(0.2), abs=1e-7)


def _costly_env():
    """One Modular-v0 env whose 32-step episodes go on through violations, with the episode safety sums and
    the Monitor of training (train.vec_transforms)."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from train.core import EnvFactory
    from train.vec_env import TrainingVecEnv
    from train.vec_transforms import EpisodeMonitor, EpisodeSafety

    kwargs = {"terminate_on_violation": False, "max_episode_steps": 32}
    vector = SyncVectorEnv([EnvFactory([], "dualarm/Modular-v0", kwargs)], autoreset_mode=AutoresetMode.DISABLED)
    return TrainingVecEnv(vector, [EpisodeSafety(1), EpisodeMonitor(1)])


def test_ppo_lagrangian_combines_advantages_with_the_multiplier():
    """On a rollout whose episodes cost more than the limit, lambda rises and the policy's advantage is
    (A_r - lambda A_c) / (1 + lambda), A_r standardized and A_c (from the cost critic) centred."""
    from train.lagrangian import PPOLagrangian

    model = PPOLagrangian("MlpPolicy", _costly_env(), cost_limit=0.0, lambda_lr=0.5, lambda_init=0.0,
                          n_steps=64, batch_size=64, n_epochs=1, seed=0)
    captured = {}
    original = type(model).__mro__[1].train  # PPO.train: see the advantages it is given

    def spy(self):
        captured["advantages"] = self.rollout_buffer.advantages.copy()
        return original(self)

    type(model).__mro__[1].train, restore = spy, original
    try:
        model.learn(64)
    finally:
        type(model).__mro__[1].train = restore
    rec = model._recorder
    assert rec.costs.sum() > 0 and rec.episode_costs, "random actions should cost something"
    lam = model.multiplier.value
    assert lam == pytest.approx(0.5)  # one Adam step from 0: lr
    parts = model._advantages
    assert parts["lambda"] == lam > 0
    assert abs(parts["reward"].mean()) < 1e-5 and parts["reward"].std() == pytest.approx(1.0, rel=1e-3)
    assert abs(parts["cost"].mean()) < 1e-5 and parts["cost"].std() > 0.01  # centred, not scaled
    expected = (parts["reward"] - lam * parts["cost"]) / (1 + lam)
    np.testing.assert_allclose(captured["advantages"], expected, rtol=1e-5, atol=1e-6)
    costly = rec.costs > 0
    assert np.all(parts["cost"][costly] != 0.0)  # steps with costs carry cost advantage


def test_sac_lagrangian_learns_a_cost_critic_and_raises_lambda():
    from train.lagrangian import SACLagrangian

    model = SACLagrangian("MlpPolicy", _costly_env(), cost_limit=0.0, lambda_lr=0.5, lambda_init=0.0,
                          learning_starts=64, buffer_size=1000, batch_size=32, train_freq=8, gradient_steps=2,
                          cost_net_arch=(32,), policy_kwargs={"net_arch": [32]}, seed=0)
    before = [p.detach().clone() for p in model.cost_critic.parameters()]
    model.learn(256)
    assert model.multiplier.value > 0, "random actions cost more than a limit of 0"
    assert model.replay_buffer.costs[: model.replay_buffer.pos].sum() > 0
    after = list(model.cost_critic.parameters())
    assert any(not np.allclose(a.detach().numpy(), b.numpy()) for a, b in zip(after, before))
