"""PPO-Lagrangian and SAC-Lagrangian: constrained RL with a cost critic and a Lagrange multiplier (Ray et
al. 2019; OmniSafe's PPOLag and SACLag, whose defaults are followed where they apply).

    max_pi  J_r(pi)   s.t.   J_c(pi) <= d          (J_c: expected episode cost, d: ``cost_limit``)
    L(pi, lambda) = J_r - lambda (J_c - d),  lambda >= 0

Each rollout: a cost critic V_c (its own MLP, trained on the cost returns like PPO's value net on the
reward's) gives cost advantages A_c by GAE with PPO's gamma and lambda; the multiplier takes one Adam step
(OmniSafe's Lagrange: lr 0.035, init 0.001) on the loss -lambda (J_c - d) with J_c the rollout's mean episode
cost, then is clipped to lambda >= 0: each step moves lambda by about lr whatever the size of J_c - d (plain
gradient ascent, lambda += lr (J_c - d), jumped to 13 within 20k steps on episode costs of ~100 and
starved the reward's signal before anything was learnt); the policy is updated by PPO's clipped objective
on the combined advantage (A_r - lambda A_c) / (1 + lambda), with A_r standardized and A_c centred over
the rollout as OmniSafe does (so lambda weighs the cost in its own units). Episodes cut by the time limit are treated
as ending there for the costs (no bootstrap). Costs come from ``info["cost"]`` and episode costs from
``info["ep_cost"]`` (train.vec_transforms.EpisodeSafety); train it with ``terminate_on_violation=False``.
"""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import obs_as_tensor, polyak_update

from dualarm_env.validation import real


class LagrangeMultiplier:
    """lambda >= 0, one Adam step per update on the loss -lambda (J_c - d), then clipped at 0 (OmniSafe)."""

    def __init__(self, cost_limit: float, lr: float = 0.035, init: float = 0.001):
        self.cost_limit = real("cost_limit", cost_limit, 0.0, low_open=False)
        self.lr = real("lambda_lr", lr, 0.0)
        self._lambda = th.nn.Parameter(th.tensor(real("lambda_init", init, 0.0, low_open=False)))
        self._optimizer = th.optim.Adam([self._lambda], lr=self.lr)

    @property
    def value(self) -> float:
        return float(self._lambda.detach())

    def update(self, episode_cost: float) -> float:
        self._optimizer.zero_grad()
        loss = -self._lambda * (float(episode_cost) - self.cost_limit)
        loss.backward()
        self._optimizer.step()
        with th.no_grad():
            self._lambda.clamp_(min=0.0)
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
        reward_adv = (buf.advantages - buf.advantages.mean()) / (buf.advantages.std() + 1e-8)
        cost_adv = adv - adv.mean()
        self._advantages = {"reward": reward_adv, "cost": cost_adv, "lambda": lam}  # for inspection
        buf.advantages = ((reward_adv - lam * cost_adv) / (1.0 + lam)).astype(np.float32)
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


class CostReplayBuffer(ReplayBuffer):
    """SB3's ReplayBuffer that also keeps ``info["cost"]`` per transition; ``sample`` leaves the batch's
    costs in ``last_costs`` (a (batch, 1) tensor)."""

    def __init__(self, buffer_size, observation_space, action_space, device="auto", n_envs=1, **kwargs):
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, **kwargs)
        self.costs = np.zeros((self.buffer_size, self.n_envs), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos):
        self.costs[self.pos] = [float(info.get("cost", 0.0)) for info in infos]
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds, env=None) -> ReplayBufferSamples:
        # ReplayBuffer._get_samples (SB3 2.x), with the costs drawn at the same env indices
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        if self.optimize_memory_usage:
            next_obs = self._normalize_obs(self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :], env)
        else:
            next_obs = self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env)
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            next_obs,
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env),
        )
        self.last_costs = self.to_torch(self.costs[batch_inds, env_indices].reshape(-1, 1))
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))


class SACLagrangian(SAC):
    """SAC with a cost critic Q_c and a Lagrange multiplier (OmniSafe's SACLag, alternating form).

    After SAC's own updates of each ``train`` call, for as many gradient steps: Q_c is regressed onto
    c + gamma (1 - done) Q_c'(s', a'), a' ~ pi(s') (a Polyak-averaged target at SAC's tau), and the actor
    takes a step on lambda / (1 + lambda) * Q_c(s, pi(s)), the cost part of OmniSafe's actor loss
    (alpha log pi - Q_r + lambda Q_c) / (1 + lambda). The multiplier steps once per ``train`` call on the
    mean cost of the episodes finished since the last one.
    """

    def __init__(self, policy, env, cost_limit: float = 1.0, lambda_lr: float = 0.035, lambda_init: float = 0.001,
                 cost_net_arch=(256, 256), **kwargs):
        self.multiplier = LagrangeMultiplier(cost_limit, lambda_lr, lambda_init)
        self.cost_net_arch = tuple(cost_net_arch)
        kwargs["replay_buffer_class"] = CostReplayBuffer
        super().__init__(policy, env, **kwargs)

    def _setup_model(self) -> None:
        super()._setup_model()
        width = int(np.prod(self.observation_space.shape)) + int(np.prod(self.action_space.shape))

        def mlp():
            layers, w = [], width
            for size in self.cost_net_arch:
                layers += [th.nn.Linear(w, size), th.nn.ReLU()]
                w = size
            return th.nn.Sequential(*layers, th.nn.Linear(w, 1)).to(self.device)

        self.cost_critic, self.cost_critic_target = mlp(), mlp()
        self.cost_critic_target.load_state_dict(self.cost_critic.state_dict())
        self.cost_optimizer = th.optim.Adam(self.cost_critic.parameters(), lr=self.lr_schedule(1.0))
        self._episode_costs: list[float] = []

    def _excluded_save_params(self):
        return [*super()._excluded_save_params(), "_episode_costs", "cost_critic", "cost_critic_target",
                "cost_optimizer"]

    def _get_torch_save_params(self):
        names, variables = super()._get_torch_save_params()
        return [*names, "cost_critic", "cost_critic_target", "cost_optimizer"], variables

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        self._episode_costs += [float(info["ep_cost"]) for info in infos if "episode" in info and "ep_cost" in info]
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        super().train(gradient_steps, batch_size)
        if self._episode_costs:
            self.logger.record("train/episode_cost", float(np.mean(self._episode_costs)))
            self.multiplier.update(float(np.mean(self._episode_costs)))
            self._episode_costs = []
        lam = self.multiplier.value
        losses = []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            costs = self.replay_buffer.last_costs
            with th.no_grad():
                next_actions, _ = self.actor.action_log_prob(data.next_observations)
                target = costs + (1 - data.dones) * self.gamma * self.cost_critic_target(
                    th.cat([data.next_observations, next_actions], dim=1))
            q = self.cost_critic(th.cat([data.observations, data.actions], dim=1))
            loss = th.nn.functional.mse_loss(q, target)
            self.cost_optimizer.zero_grad()
            loss.backward()
            self.cost_optimizer.step()
            losses.append(loss.item())
            if lam > 0:
                actions, _ = self.actor.action_log_prob(data.observations)
                penalty = lam / (1 + lam) * self.cost_critic(th.cat([data.observations, actions], dim=1)).mean()
                self.actor.optimizer.zero_grad()
                penalty.backward()
                self.actor.optimizer.step()
            polyak_update(self.cost_critic.parameters(), self.cost_critic_target.parameters(), self.tau)
        self.logger.record("train/lagrange_multiplier", lam)
        self.logger.record("train/cost_critic_loss", float(np.mean(losses)))
