"""PPO-Lagrangian: constrained RL with a cost critic and a Lagrange multiplier (Ray et al. 2019; the
PPOLag of OmniSafe, whose defaults are followed where they apply).

    max_pi  J_r(pi)   s.t.   J_c(pi) <= d          (J_c: expected episode cost, d: ``cost_limit``)
    L(pi, lambda) = J_r - lambda (J_c - d),  lambda >= 0

Each rollout: a cost critic V_c (its own MLP, trained on the cost returns like PPO's value net on the
reward's) gives cost advantages A_c by GAE with PPO's gamma and lambda; the multiplier takes one projected
gradient-ascent step on the rollout's mean episode cost, lambda <- max(0, lambda + lr (J_c - d)) (OmniSafe
uses Adam on the same objective, lr 0.035, init 0.001); the policy is updated by PPO's clipped objective
on the combined advantage (A_r - lambda A_c) / (1 + lambda). Episodes cut by the time limit are treated
as ending there for the costs (no bootstrap). Costs come from ``info["cost"]`` and episode costs from
``info["ep_cost"]`` (train.core.EpisodeSafety); train it with ``terminate_on_violation=False``.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import obs_as_tensor

from dualarm_env.validation import real


class LagrangeMultiplier:
    """lambda >= 0, one projected gradient-ascent step per update: lambda <- max(0, lambda + lr (J_c - d))."""

    def __init__(self, cost_limit: float, lr: float = 0.035, init: float = 0.001):
        self.cost_limit = real("cost_limit", cost_limit, 0.0, low_open=False)
        self.lr = real("lambda_lr", lr, 0.0)
        self.value = real("lambda_init", init, 0.0, low_open=False)

    def update(self, episode_cost: float) -> float:
        self.value = max(0.0, self.value + self.lr * (float(episode_cost) - self.cost_limit))
        return self.value


class _CostRecorder(BaseCallback):
    """Per-step costs, finished episodes' costs and the last step's dones of one rollout."""

    def __init__(self, n_steps: int, n_envs: int):
        super().__init__()
        self.costs = np.zeros((n_steps, n_envs), dtype=np.float32)
        self.episode_costs: list[float] = []
        self.dones = np.zeros(n_envs, dtype=np.float32)
        self.t = 0

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        if self.t < self.costs.shape[0]:
            self.costs[self.t] = [float(info.get("cost", 0.0)) for info in infos]
        self.episode_costs += [float(info["ep_cost"]) for info in infos if "episode" in info and "ep_cost" in info]
        self.dones = np.asarray(self.locals["dones"], dtype=np.float32)
        self.t += 1
        return True


class PPOLagrangian(PPO):
    """SB3's PPO with a cost critic and a Lagrange multiplier (module docstring); other kwargs are PPO's."""

    def __init__(self, policy, env, cost_limit: float = 1.0, lambda_lr: float = 0.035, lambda_init: float = 0.001,
                 cost_net_arch=(64, 64), **kwargs):
        self.multiplier = LagrangeMultiplier(cost_limit, lambda_lr, lambda_init)
        self.cost_net_arch = tuple(cost_net_arch)
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        layers, width = [], int(np.prod(self.observation_space.shape))
        for size in self.cost_net_arch:
            layers += [th.nn.Linear(width, size), th.nn.Tanh()]
            width = size
        self.cost_net = th.nn.Sequential(*layers, th.nn.Linear(width, 1)).to(self.device)
        self.cost_optimizer = th.optim.Adam(self.cost_net.parameters(), lr=self.lr_schedule(1.0))

    def _excluded_save_params(self):
        return [*super()._excluded_save_params(), "_recorder", "_advantages", "cost_net", "cost_optimizer"]

    def _get_torch_save_params(self):
        names, variables = super()._get_torch_save_params()
        return [*names, "cost_net", "cost_optimizer"], variables

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps) -> bool:
        self._recorder = _CostRecorder(n_rollout_steps, env.num_envs)
        self._recorder.init_callback(self)
        both = CallbackList([callback, self._recorder])
        both.init_callback(self)
        return super().collect_rollouts(env, both, rollout_buffer, n_rollout_steps)

    def _cost_values(self, obs) -> np.ndarray:
        with th.no_grad():
            return self.cost_net(obs_as_tensor(obs, self.device).float()).squeeze(-1).cpu().numpy()

    def train(self) -> None:
        buf, rec = self.rollout_buffer, self._recorder
        n_steps, n_envs = rec.costs.shape
        obs = buf.observations.reshape(n_steps * n_envs, -1)
        values = self._cost_values(obs).reshape(n_steps, n_envs)
        last = self._cost_values(self._last_obs)
        adv, gae = np.zeros_like(values), np.zeros(n_envs, dtype=np.float32)
        for t in reversed(range(n_steps)):  # GAE on the costs, as SB3 computes it on the rewards
            alive = 1.0 - (rec.dones if t == n_steps - 1 else buf.episode_starts[t + 1])
            following = last if t == n_steps - 1 else values[t + 1]
            delta = rec.costs[t] + self.gamma * following * alive - values[t]
            gae = delta + self.gamma * self.gae_lambda * alive * gae
            adv[t] = gae
        returns = adv + values
        if rec.episode_costs:
            self.multiplier.update(float(np.mean(rec.episode_costs)))
        lam = self.multiplier.value
        self._advantages = {"reward": buf.advantages.copy(), "cost": adv, "lambda": lam}  # for inspection
        buf.advantages = ((buf.advantages - lam * adv) / (1.0 + lam)).astype(np.float32)
        super().train()
        self._train_cost_critic(obs, returns.reshape(-1))
        self.logger.record("train/lagrange_multiplier", lam)
        if rec.episode_costs:
            self.logger.record("train/episode_cost", float(np.mean(rec.episode_costs)))

    def _train_cost_critic(self, obs, returns):
        x = obs_as_tensor(obs, self.device).float()
        y = th.as_tensor(returns, dtype=th.float32, device=self.device)
        losses = []
        for _ in range(self.n_epochs):
            for idx in th.randperm(len(x), device=self.device).split(self.batch_size):
                loss = th.nn.functional.mse_loss(self.cost_net(x[idx]).squeeze(-1), y[idx])
                self.cost_optimizer.zero_grad()
                loss.backward()
                self.cost_optimizer.step()
                losses.append(loss.item())
        self.logger.record("train/cost_value_loss", float(np.mean(losses)))
