"""The training methods beside the shield: cost shaping and residual RL on the planner, and the env a
policy acts in (the same for training and evaluation).

- cost penalty: reward - cost_weight * cost, the cost-shaping baseline of the safe-RL libraries (OmniSafe,
  FSRL); it trains with ``terminate_on_violation=False`` so costs, not endings, teach.
- ``ResidualOnExpert(env)``: the policy's action is added to the RNN planner's (then clipped and, if the
  env is shielded, filtered): residual RL; a policy that outputs 0 is the planner (``residual_action``:
  the rule, which the training envs apply to all sub-envs at once).
- action penalty: reward - weight * mean(a^2) of the policy's own action, in training only: with the
  residual it pulls the correction to exactly zero where the planner needs none (residual policy
  learning's action regularisation); evaluation scores the task's reward alone.
- early termination (``max_tracking_error``): in training only, the episode ends (terminated) once the
  summed tracking error exceeds it: the early termination of motion-tracking RL, so that a policy far off
  its targets, where the saturating reward is flat, loses its survival bonus instead of drifting (a shield
  removes the violations that would otherwise end such episodes).
- ``lagrangian``: PPO-Lagrangian (train/lagrangian.py), a cost critic and a multiplier toward a cost limit.

The penalties and the early termination act on the arrays of a vector step (``train.vec_transforms``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace

import gymnasium as gym
import numpy as np

from dualarm_env.validation import real

CONSTRAINTS = ("none", "penalty", "lagrangian")  # how costs enter training (the shield is a separate choice)


def residual_action(expert, action, scale: float) -> np.ndarray:
    """``clip(expert + scale * action, -1, 1)`` (float32): the residual's action, of one env or a batch."""
    return np.clip(expert + scale * np.asarray(action, dtype=np.float32), -1.0, 1.0)


class ResidualOnExpert(gym.Wrapper):
    """Acts ``clip(expert(obs) + scale * a, -1, 1)`` with the planner as expert (``planners.ExpertPolicy``);
    ``info["action_expert"]`` records the expert's part. The action space stays [-1, 1]^n. A scale below 1
    (residual policy learning's usual choice) keeps a policy whose output is only near zero near the
    planner, and its exploration noise small beside the planner's command."""

    def __init__(self, env: gym.Env, solver: str = "rnn", scale: float = 1.0):
        super().__init__(env)
        from planners.policy import ExpertPolicy

        self.scale = real("residual_scale", scale, 0.0, high=1.0)
        self.expert = ExpertPolicy(env, planner=solver)
        self._obs = None

    def reset(self, **kwargs):
        self._obs, info = self.env.reset(**kwargs)
        self.expert.reset()
        return self._obs, info

    def step(self, action):
        expert, _ = self.expert.predict(self._obs)
        combined = residual_action(expert, action, self.scale)
        self._obs, reward, terminated, truncated, info = self.env.step(combined)
        info["action_expert"] = expert
        return self._obs, reward, terminated, truncated, info


def policy_env(env_id: str, shield: str = "none", residual: bool = False, residual_scale: float = 1.0,
               **env_kwargs) -> gym.Env:
    """The env a policy of this method acts in: shielded or not, residual on the planner or not."""
    env = gym.make(env_id, shield=None if shield == "none" else shield, **env_kwargs)
    return ResidualOnExpert(env, scale=residual_scale) if residual else env


@dataclass(frozen=True)
class Method:
    """What a run trains, apart from its env and seed: one value that names its run folder (``tag``) and its
    group in ``python -m evaluate agents`` (``label``), so the two names cannot disagree."""

    algo: str = "ppo"
    shield: str = "none"
    constraint: str = "none"
    residual: bool = False
    residual_scale: float = 1.0
    action_penalty: float = 0.0
    max_tracking_error: float | None = None
    pretrain: str | None = None

    @classmethod
    def of(cls, cfg) -> Method:
        """The method of a train config: a ``ResolvedConfig`` (its fields) or a partial dict (missing keys
        take the defaults); a None shield is ``"none"``."""
        get = cfg.get if isinstance(cfg, Mapping) else lambda name: getattr(cfg, name, None)
        return cls(**{f.name: get(f.name) for f in fields(cls) if get(f.name) is not None})

    @property
    def tag(self) -> str:
        """The run folder's method part: the shield, then any constraint, residual, action penalty, episode
        end and BC pretraining, e.g. ``rnn-residual0.1``."""
        parts = [self.shield]
        if self.constraint != "none":
            parts.append(self.constraint)
        if self.residual:
            parts.append("residual" if self.residual_scale == 1.0 else f"residual{self.residual_scale:g}")
        if self.action_penalty:
            parts.append(f"actpen{self.action_penalty:g}")
        if self.max_tracking_error:
            parts.append(f"end{self.max_tracking_error:g}")
        if self.pretrain:
            parts.append(self.pretrain)
        return "-".join(parts)

    @property
    def shielded(self) -> bool:
        """Whether the policy acts through a shield."""
        return self.shield != "none"

    def canonical(self) -> Method:
        """The evaluation group's method: the shield by its registered name, not an alias (``"daqp"`` is
        ``"qp"``), and what does not act set to its default (a residual scale without the residual, a zero
        action penalty or episode end), so one method is one group whichever way its config spelled it (the
        run folder keeps its ``tag``)."""
        from planners.solver_registry import canonical_solver

        return replace(self, shield=canonical_solver(self.shield), action_penalty=self.action_penalty or 0.0,
                       residual_scale=self.residual_scale if self.residual else 1.0,
                       max_tracking_error=self.max_tracking_error or None, pretrain=self.pretrain or None)

    @classmethod
    def from_label(cls, label: str) -> Method:
        """The method whose ``label`` is ``label``: how an rl_benchmark.json whose records name their method by
        its label alone is read back; a ValueError for a text no method has as its label."""
        head, _, rest = label.partition(" / shield ")
        shield, *parts = rest.split(" / ")
        values = {"algo": head.removesuffix("+bc"), "shield": shield, "pretrain": "bc" if head.endswith("+bc") else None}
        for part in parts:
            word, _, number = part.partition(" x") if part.startswith("residual") else (part, "", "")
            if part in CONSTRAINTS[1:]:
                values["constraint"] = part
            elif word == "residual":
                values.update(residual=True, residual_scale=float(number or 1.0))
            elif part.startswith("action penalty "):
                values["action_penalty"] = float(part.removeprefix("action penalty "))
            elif part.startswith("ends at error > ") and part.endswith(" m"):
                values["max_tracking_error"] = float(part.removeprefix("ends at error > ").removesuffix(" m"))
            else:
                raise ValueError(f"not a method's label: {label!r} (its part {part!r})")
        try:
            method = cls(**values)
        except (TypeError, ValueError) as error:
            raise ValueError(f"not a method's label: {label!r}") from error
        if not shield or method.label != label:
            raise ValueError(f"not a method's label: {label!r}")
        return method

    @property
    def label(self) -> str:
        """The evaluation group: algorithm (+ BC pretraining), shield, then the rest in words, e.g.
        ``ppo / shield rnn / residual x0.1``."""
        parts = [f"{self.algo}{'+bc' if self.pretrain else ''}", f"shield {self.shield}"]
        if self.constraint != "none":
            parts.append(self.constraint)
        if self.residual:
            parts.append("residual" + ("" if self.residual_scale == 1.0 else f" x{self.residual_scale:g}"))
        if self.action_penalty:
            parts.append(f"action penalty {self.action_penalty:g}")
        if self.max_tracking_error:
            parts.append(f"ends at error > {self.max_tracking_error:g} m")
        return " / ".join(parts)


def method_tag(cfg: dict) -> str:
    """The run folder's method part (``Method.of(cfg).tag``)."""
    return Method.of(cfg).tag


def algo_class(algo: str, constraint: str = "none"):
    """The SB3 class that trains (and loads) a run of this method."""
    from stable_baselines3 import PPO, SAC

    if constraint == "lagrangian":
        if algo not in ("ppo", "sac"):
            raise ValueError(f"constraint 'lagrangian' needs algo 'ppo' or 'sac', got {algo!r}")
        from train.lagrangian import PPOLagrangian, SACLagrangian

        return {"ppo": PPOLagrangian, "sac": SACLagrangian}[algo]
    return {"ppo": PPO, "sac": SAC, "bc": PPO}[algo]
