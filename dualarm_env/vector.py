"""Vector environments of N DualArmEnvs: compiled where they can be, else a synchronous vector.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **env_kwargs)`` calls
``make_vector_env``, which returns

- ``DualArmVectorEnv`` unshielded or with a filter that offers a compiled batch (``filters.py``:
  ``batched``; planners' shields do for their built-in recipe with the RNN or an exact backend), in
  either mode: compiled calls (batch.py) advance every sub-env through the substeps of its control step,
  in parallel over sub-envs, with the shield in the loop. The engine (physics.py: one PyBullet client per
  sub-env) is asked only where DualArmEnv asks it: in kinematic mode when a sub-env's covering spheres
  overlap (its client made on first need), in dynamic mode for each substep's physics (every waiting
  sub-env in one call of ``Engine.advance``; its client also answers its contacts); exact QP solves run in
  Python; everything else stays compiled. For the same seeds and actions each
  sub-env gives what a DualArmEnv gives (observations, rewards, costs, terminations, infos:
  tests/test_vector.py).
- ``SyncDualArmVectorEnv`` with a filter that has no compiled batch (a ``UserWarning`` names its type) or
  ``render_mode="human"``: Gymnasium's SyncVectorEnv of DualArmEnvs with the same interface.

Autoreset follows Gymnasium 1.x (``autoreset_mode``, default ``AutoresetMode.NEXT_STEP``): the step after a
sub-env ends resets it and ignores its action (reward 0, not terminated, its reset info);
``SAME_STEP`` returns the reset observation at once, the final observation and info in
``info["final_obs"]`` / ``info["final_info"]``; ``DISABLED`` leaves resets to
``reset(options={"reset_mask": mask})``. Infos are one dict of arrays, each key with its mask ``"_key"``.
Episodes are truncated after ``max_episode_steps`` (the id's, passed by ``make_vec``).
"""

from __future__ import annotations

import warnings
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space

from dualarm_env.env import DualArmEnv
from dualarm_env.filters import FilterState, is_filter
from dualarm_env.stepping import SubEnvs, compiled_filter
from dualarm_env.validation import integer

AUTORESET_MODES = tuple(AutoresetMode)
MAX_NUM_ENVS = 65536


def make_vector_env(num_envs: int = 1, max_episode_steps: int | None = None,
                    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, **env_kwargs) -> VectorEnv:
    """The vector env of ``num_envs`` DualArmEnvs made with ``env_kwargs`` (module docstring): compiled when
    it can be (a filter with a compiled batch, or none), else synchronous."""
    num_envs = integer("num_envs", num_envs, 1, MAX_NUM_ENVS)
    autoreset_mode = _autoreset_mode(autoreset_mode)
    if max_episode_steps is not None:
        max_episode_steps = integer("max_episode_steps", max_episode_steps, 1, 10**9)
    template = DualArmEnv(**env_kwargs)
    filter_batch = None
    if template.render_mode != "human":
        filter_batch = _filter_batch(template, num_envs)
        if template.shield is None or filter_batch is not None:
            return DualArmVectorEnv(template, num_envs, filter_batch, max_episode_steps, autoreset_mode, env_kwargs)
    shield, uncompiled = env_kwargs.get("shield"), template.render_mode != "human"
    why = _no_batch(template.shield) if uncompiled else ""
    template.close()
    if is_filter(shield) and num_envs > 1:
        raise ValueError("shield must be None or a registered name for a vector env of several sub-envs (each "
                         f"sub-env needs its own filter), got the object {shield!r}")
    if uncompiled:  # a filter without a batched path: say so, the synchronous vector is far slower
        warnings.warn(f"the filter {why}: make_vector_env falls back to SyncDualArmVectorEnv (DualArmEnvs stepped "
                      "one by one)", UserWarning, stacklevel=2)
    return SyncDualArmVectorEnv(num_envs, max_episode_steps, autoreset_mode, env_kwargs)


def _no_batch(shield) -> str:
    """Why ``shield`` has no batched path (filters.BatchableFilter), naming its type."""
    name = type(shield).__name__
    batched = getattr(shield, "batched", None)
    owner = getattr(batched, "__self__", shield)
    if callable(batched) and owner is not shield:
        return f"{name}'s batched() is its {type(owner).__name__}'s, which would skip {name}.filter()"
    if callable(batched):
        return f"{name} cannot be compiled in this configuration (its batched() returned None)"
    return f"{name} has no batched() (filters.BatchableFilter)"


def _autoreset_mode(mode) -> AutoresetMode:
    try:
        return AutoresetMode(mode)
    except ValueError:
        raise ValueError(f"autoreset_mode must be one of {[m.value for m in AUTORESET_MODES]}, got {mode!r}") from None


def _filter_batch(env: DualArmEnv, num_envs: int):
    """The compiled batch of the env's filter (None: unshielded, or the filter offers none)."""
    if env.shield is None:
        return None
    state = FilterState(env.q, env.qdot, env.qdot_max.copy(), env.physics_dt, env.mode, env.world)
    return compiled_filter(env.shield, num_envs, state, env.robot)


class SyncDualArmVectorEnv(SyncVectorEnv):
    """Gymnasium's SyncVectorEnv of DualArmEnvs (each in a TimeLimit when ``max_episode_steps`` is given)."""

    compiled = False

    def __init__(self, num_envs, max_episode_steps, autoreset_mode, env_kwargs):
        def make():
            env = DualArmEnv(**env_kwargs)
            return env if max_episode_steps is None else gym.wrappers.TimeLimit(env, max_episode_steps)

        super().__init__([make] * num_envs, autoreset_mode=autoreset_mode)
        self.max_episode_steps = max_episode_steps


class DualArmVectorEnv(VectorEnv):
    """N DualArmEnvs stepped by compiled kernels (module docstring). Make it with ``gymnasium.make_vec`` or
    ``make_vector_env``."""

    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}
    compiled = True

    def __init__(self, template: DualArmEnv, num_envs: int, filter_batch, max_episode_steps, autoreset_mode,
                 env_kwargs):
        self._closed = False
        self.template, self.num_envs, self.filter = template, num_envs, filter_batch
        self.env_kwargs = dict(env_kwargs)
        self.robot, self.task, self.kinematics = template.robot, template.task, template.kinematics
        self.max_episode_steps, self.autoreset_mode = max_episode_steps, autoreset_mode
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode, "render_fps": template.metadata["render_fps"]}
        self.render_mode = template.render_mode
        self.single_observation_space, self.single_action_space = template.observation_space, template.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_layout = template.observation_layout
        self.qdot_max = template.qdot_max
        #: the sub-envs' substeps, state and records (stepping.py), on their engine (physics.Engine: one row per
        #: sub-env, the template's engine widened)
        self.sub_envs = SubEnvs(template, num_envs, template.engine.widened(num_envs), filter_batch)
        self.state, self.engine, self.references = self.sub_envs.state, self.sub_envs.engine, self.sub_envs.references
        self.model_errors = template.model_errors  # drawn per sub-env at its reset, as DualArmEnv draws them
        self.dynamic = template.mode == "dynamic"
        self._np_random = [None] * num_envs
        self.elapsed = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)
        self._reset_done = False

    @property
    def contact_queries(self) -> int:
        """Substeps at which the engine was asked about contacts (the covering spheres overlapped)."""
        return self.sub_envs.contact_queries

    @property
    def model_draws(self) -> list:
        """Each sub-env's model errors of its episode (model_errors.Draw)."""
        return self.sub_envs.model_draws

    # ----------------------------------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        self._check_open()
        seeds = self._seeds(seed)
        mask = np.ones(self.num_envs, dtype=np.bool_)
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got "
                                 f"{mask!r}")
        unknown = set(options or {}) - {"reset_mask", "model_draw"}
        if unknown:
            raise ValueError(f"options takes 'reset_mask' and 'model_draw', got {sorted(unknown)}")
        chosen = (options or {}).get("model_draw")  # one setting for every reset sub-env (DualArmEnv.reset)
        if chosen is not None:
            self.model_errors.chosen(chosen)  # checked before any sub-env resets
        self._reset_envs(mask, seeds, chosen)
        self._reset_done = True
        obs, _, info = self.sub_envs.observe(mask)
        if not mask.all():  # the others keep their current observation
            obs_all, _, _ = self.sub_envs.observe(np.ones(self.num_envs, dtype=np.bool_))
            obs_all[mask] = obs[mask]
            obs = obs_all
        return obs, _masked(info, mask)

    def _seeds(self, seed):
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed must be None, an int or {self.num_envs} seeds (one per sub-env), got {seed!r}")
        return seeds

    def _reset_envs(self, mask, seeds, chosen=None):
        for i in np.flatnonzero(mask):
            if seeds[i] is not None or self._np_random[i] is None:
                self._np_random[i], _ = seeding.np_random(seeds[i])
            self.sub_envs.start(i, self._np_random[i], seeds[i] is not None, chosen)
        self.elapsed[mask] = 0
        self._autoreset[mask] = False
        self.sub_envs.started(mask)

    @property
    def np_random(self):
        """The sub-envs' generators (each reset seeds its own, as DualArmEnv's reset does)."""
        return tuple(self._np_random)

    # ----------------------------------------------------------------------------------------------
    def step(self, actions):
        self._check_open()
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=float)
        shape = (self.num_envs, self.robot.n)
        if actions.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {actions.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(actions), axis=1))
        if len(bad):
            raise ValueError(f"actions must be finite: sub-env {int(bad[0])} got {actions[bad[0]]}")
        if self.autoreset_mode == AutoresetMode.DISABLED and self._autoreset.any():
            raise RuntimeError(f"sub-envs {np.flatnonzero(self._autoreset).tolist()} have ended: with autoreset "
                               "disabled, reset them first (reset(options={'reset_mask': mask}))")
        actions = np.clip(actions, -1.0, 1.0)
        stepping = np.ones(self.num_envs, dtype=np.bool_)
        resetting = np.zeros(self.num_envs, dtype=np.bool_)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            resetting = self._autoreset.copy()
            stepping = ~resetting
        obs, rewards, terminated, info = self.sub_envs.step(actions, stepping)
        self.elapsed[stepping] += 1
        truncated = np.zeros(self.num_envs, dtype=np.bool_)
        if self.max_episode_steps is not None:
            truncated = stepping & (self.elapsed >= self.max_episode_steps)
        ended = terminated | truncated
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = obs[i].copy()
            final_info = _masked(info, ended)
            resetting = ended
            stepping = ~ended
        out = _masked(info, stepping)
        if resetting.any():  # these sub-envs start again (NEXT_STEP: their actions were ignored)
            self._reset_envs(resetting, [None] * self.num_envs)
            reset_obs, _, reset_info = self.sub_envs.observe(resetting)
            obs[resetting] = reset_obs[resetting]
            out = _merge(out, _masked(reset_info, resetting), resetting)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            out.update({"final_obs": final_obs, "_final_obs": ended.copy(), "final_info": final_info,
                        "_final_info": ended.copy()})
        self._autoreset = ended if self.autoreset_mode != AutoresetMode.SAME_STEP else np.zeros_like(ended)
        return obs, rewards, terminated, truncated, out

    # ----------------------------------------------------------------------------------------------
    def render(self):
        """One RGB frame per sub-env (``render_mode="rgb_array"``), each from its own client."""
        self._check_open()
        if self.render_mode != "rgb_array":
            return None
        t = self.template
        x_d, _ = self.references(self.state.sim_time)
        frames = []
        for i in range(self.num_envs):
            frames.append(self.engine.render(i, self.state.q[i], self.state.qdot[i], t.width, t.height, t.camera,
                                             x_d[i] if self._reset_done else None))
        return tuple(frames)

    def close_extras(self, **kwargs):
        if not self._closed:
            self._closed = True
            self.engine.close()  # the template's client with it
            self.template.close()

    def _check_open(self):
        if self._closed:
            raise RuntimeError("this vector env is closed: make a new one")


def _masked(info: dict, mask) -> dict:
    """Gymnasium's vector info: every key with its mask ``"_key"`` (nested dicts alike); no key when no
    sub-env has it (as SyncVectorEnv's)."""
    out = {}
    if not np.any(mask):
        return out
    for key, value in info.items():
        out[key] = _masked(value, mask) if isinstance(value, dict) else value
        out[f"_{key}"] = np.asarray(mask, dtype=np.bool_).copy()
    return out


def _merge(info: dict, other: dict, rows) -> dict:
    """``info`` with ``other``'s values and masks taken in ``rows`` (keys of either kept)."""
    out = dict(info)
    for key, value in other.items():
        if key.startswith("_"):
            continue
        mask = other[f"_{key}"]
        if isinstance(value, dict):
            out[key] = _merge(info.get(key, {}), value, rows)
        elif key in info:
            merged = np.array(info[key], copy=True)
            merged[rows] = value[rows]
            out[key] = merged
        else:
            out[key] = value
        out[f"_{key}"] = info.get(f"_{key}", np.zeros_like(mask)) & ~rows | mask
    return out
