"""Model errors the planner does not know: a control delay, weaker motors and a payload at each hand.

A real arm differs from the model its planner uses. Three env parameters (``DualArmEnv(control_delay=...,
effort_scale=..., payload=...)``) make the simulated arm differ in the ways published residual policies
correct; each is one value or a range ``(low, high)`` drawn uniformly per episode from the env's
``np_random`` (a delay's range is of whole steps, both ends included):

- ``control_delay`` (control steps, 0-``MAX_CONTROL_DELAY``): an action reaches the robot that many steps
  late; until then the robot gets zero velocity. The delay sits between the agent and the robot's safety
  shield, which filters what reaches the robot at the state it is in (the shield runs on the robot side).
- ``effort_scale`` (0-1]: every motor's effort limit times this (dynamic mode).
- ``payload`` (kg, 0-``MAX_PAYLOAD``): a point mass at each hand, its weight not compensated (dynamic mode,
  ``physics="mujoco"``).

The nominal values (0, 1.0, 0.0) leave the env as it is and draw nothing from its generator.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

#: control steps: the largest control delay (a second at the default 40 ms)
MAX_CONTROL_DELAY = 25
#: kg per hand: the largest payload
MAX_PAYLOAD = 20.0


def _range(name: str, value, low: float, high: float, whole: bool, low_open: bool = False) -> tuple:
    """(low, high) of a value or a (low, high) pair within the allowed interval, else ValueError."""
    kind = "a whole number" if whole else "a number"
    allowed = f"{'(' if low_open else '['}{low:g}, {high:g}]"
    pair = value if isinstance(value, (tuple, list, np.ndarray)) else (value, value)
    if len(pair) != 2:
        raise ValueError(f"{name} must be {kind} in {allowed} or a (low, high) pair of them, got {value!r}")
    out = []
    for v in pair:
        ok = isinstance(v, numbers.Integral) if whole else isinstance(v, numbers.Real)
        if isinstance(v, bool) or not ok or not np.isfinite(v) or v > high or v < low or (low_open and v == low):
            raise ValueError(f"{name} must be {kind} in {allowed} or a (low, high) pair of them, got {value!r}")
        out.append(int(v) if whole else float(v))
    if out[0] > out[1]:
        raise ValueError(f"{name}'s range must have low <= high, got {value!r}")
    return tuple(out)


@dataclass(frozen=True)
class Draw:
    """One episode's model errors."""

    control_delay: int = 0
    effort_scale: float = 1.0
    payload: float = 0.0


@dataclass(frozen=True)
class ModelErrors:
    """The declared ranges (module docstring); ``of`` validates what a user passes."""

    control_delay: tuple = (0, 0)
    effort_scale: tuple = (1.0, 1.0)
    payload: tuple = (0.0, 0.0)

    @classmethod
    def of(cls, control_delay=0, effort_scale=1.0, payload=0.0) -> ModelErrors:
        return cls(_range("control_delay", control_delay, 0, MAX_CONTROL_DELAY, whole=True),
                   _range("effort_scale", effort_scale, 0.0, 1.0, whole=False, low_open=True),
                   _range("payload", payload, 0.0, MAX_PAYLOAD, whole=False))

    @property
    def motors_nominal(self) -> bool:
        """The motors and the hands are the model's (any delay aside)."""
        return self.effort_scale == (1.0, 1.0) and self.payload == (0.0, 0.0)

    @property
    def nominal(self) -> bool:
        return self.motors_nominal and self.control_delay == (0, 0)

    @property
    def worst(self) -> Draw:
        """The ends that weaken the motors most: the smallest effort scale, the largest payload."""
        return Draw(self.control_delay[1], self.effort_scale[0], self.payload[1])

    def chosen(self, values) -> Draw:
        """A Draw (or a dict of its fields) checked to lie within the declared ranges (``reset(options=
        {"model_draw": ...})``: an episode at a stated setting)."""
        fields = values.__dict__ if isinstance(values, Draw) else dict(values)
        unknown = set(fields) - set(Draw.__dataclass_fields__)
        if unknown:
            raise ValueError(f"model_draw takes {sorted(Draw.__dataclass_fields__)}, got {sorted(unknown)}")
        draw = Draw(**fields)
        for name in Draw.__dataclass_fields__:
            low, high = getattr(self, name)
            if not low <= getattr(draw, name) <= high:
                raise ValueError(f"model_draw's {name} must be within the env's declared [{low:g}, {high:g}], got "
                                 f"{getattr(draw, name)!r}")
        return draw

    def draw(self, rng: np.random.Generator) -> Draw:
        """One episode's values: each range's uniform draw (``rng`` is used only for ranges)."""
        delay, scale, payload = self.control_delay, self.effort_scale, self.payload
        return Draw(int(rng.integers(delay[0], delay[1] + 1)) if delay[0] < delay[1] else delay[0],
                    float(rng.uniform(*scale)) if scale[0] < scale[1] else scale[0],
                    float(rng.uniform(*payload)) if payload[0] < payload[1] else payload[0])


def start_episode(errors: ModelErrors, engine, i: int, rng: np.random.Generator, chosen=None,
                  current: Draw = Draw()) -> Draw:
    """Sub-env i's model errors for its new episode: ``chosen`` (checked against the ranges), else drawn
    where ranges are declared, else ``current``; set on its engine's motors and hands."""
    if chosen is None and errors.nominal:
        return current
    draw = errors.draw(rng) if chosen is None else errors.chosen(chosen)
    if not errors.motors_nominal:
        engine.set_model(i, draw.effort_scale, draw.payload)
    return draw


class ActionDelay:
    """Each sub-env's actions, handed on ``delay`` control steps late (zeros until then)."""

    def __init__(self, num_envs: int, n: int, max_delay: int):
        self.buffer = np.zeros((num_envs, max_delay + 1, n))
        self.delay = np.zeros(num_envs, dtype=np.int64)
        self.steps = np.zeros(num_envs, dtype=np.int64)

    def reset(self, mask, delays) -> None:
        self.buffer[mask] = 0.0
        self.delay[mask] = delays
        self.steps[mask] = 0

    def __call__(self, actions: np.ndarray, mask=None) -> np.ndarray:
        """The actions that reach the sub-envs in ``mask`` (all by default) this step; the others' rows are
        their own actions, unused."""
        rows = np.arange(len(actions)) if mask is None else np.flatnonzero(mask)
        size = self.buffer.shape[1]
        out = np.array(actions, dtype=float)
        self.buffer[rows, self.steps[rows] % size] = actions[rows]
        late = self.steps[rows] - self.delay[rows]
        out[rows] = np.where((late >= 0)[:, None], self.buffer[rows, late % size], 0.0)
        self.steps[rows] += 1
        return out

    def in_flight(self) -> np.ndarray:
        """(N, max_delay, n): each sub-env's actions sent but not yet arrived, the next to arrive first, zeros
        after them. With a delay the robot's next motions depend on these, so an observation that holds
        them keeps the delayed task a Markov decision process."""
        num_envs, size, n = self.buffer.shape
        out = np.zeros((num_envs, size - 1, n))
        for slot in range(size - 1):
            sent = self.steps - self.delay + slot  # the step that sent the action arriving `slot` steps from now
            rows = np.flatnonzero((slot < self.delay) & (sent >= 0))
            out[rows, slot] = self.buffer[rows, sent[rows] % size]
        return out
