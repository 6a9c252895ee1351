"""The observation, declared once: each term's name, size, bounds and getter generate the space, the
layout (name -> slice) and the vector, so the three cannot drift apart. A frame holds what the terms read
(``tracking_observation``: ``q``, ``qdot``, ``ee``, ``x_d``, ``xdot_d``, the pair distances ``d`` and, with a
control delay, the actions in flight ``in_flight``), for one env or, with a leading sub-env axis, for a batch."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces


@dataclass(frozen=True)
class ObservationTerm:
    name: str
    size: int
    low: np.ndarray
    high: np.ndarray
    get: Callable  # frame -> (..., size) array
    doc: str = ""


class ObservationSpec:
    """The terms, in order; ``from_frame`` gives the observation of a frame (stepping.SubEnvs.observe)."""

    def __init__(self, terms):
        self.terms = tuple(terms)
        for term in self.terms:
            if term.low.shape != (term.size,) or term.high.shape != (term.size,):
                raise ValueError(f"observation term {term.name!r}: bounds must have shape ({term.size},)")
        edges = np.cumsum([0] + [t.size for t in self.terms])
        self.layout = {t.name: slice(int(a), int(b)) for t, a, b in zip(self.terms, edges[:-1], edges[1:])}
        low = np.concatenate([t.low for t in self.terms]).astype(np.float32)
        high = np.concatenate([t.high for t in self.terms]).astype(np.float32)
        self.space = spaces.Box(low, high, dtype=np.float32)

    def from_frame(self, frame) -> np.ndarray:
        """The observation of a frame, or a batch of them: each term's getter keeps leading (batch) axes,
        so a frame of arrays with a leading sub-env axis gives (N, size) (the batched vector env's)."""
        obs = np.concatenate([term.get(frame) for term in self.terms], axis=-1)
        return np.clip(obs, self.space.low, self.space.high).astype(np.float32)


def tracking_observation(robot, max_delay: int = 0) -> ObservationSpec:
    """The default observation: joints, hands, references, errors and per-arm key-point clearances; with a
    control delay of up to ``max_delay`` steps (model_errors.py) also the actions sent and not yet arrived
    (``ActionDelay.in_flight``), without which the delayed task is not Markov."""
    n, m = robot.n, robot.m
    q_lower, q_upper, qdot_max = robot.limits
    lo_ws, hi_ws = (np.array(v, dtype=float)[list(robot.task_axes)] for v in robot.workspace)
    a, b = (len(points) for points in robot.key_points)
    reach = np.full(2 * m, 5.0)

    def flat(x):  # (..., 2, m) -> (..., 2 m): one arm after the other, batch axes kept
        return x.reshape(*x.shape[:-2], -1)

    in_flight = [ObservationTerm("actions_in_flight", max_delay * n, np.full(max_delay * n, -1.0),
                                 np.full(max_delay * n, 1.0), lambda f: f["in_flight"].reshape(
                                     *f["in_flight"].shape[:-2], -1),
                                 "actions sent and not yet arrived, the next to arrive first, zeros after them")]
    return ObservationSpec([
        ObservationTerm("q", n, q_lower - 1.0, q_upper + 1.0, lambda f: f["q"], "joint angles (rad)"),
        ObservationTerm("qdot", n, -1.5 * qdot_max, 1.5 * qdot_max, lambda f: f["qdot"], "joint velocities (rad/s)"),
        ObservationTerm("ee", 2 * m, np.tile(lo_ws, 2), np.tile(hi_ws, 2), lambda f: flat(f["ee"]),
                        "hand positions x_1, x_2 in task space (m)"),
        ObservationTerm("x_d", 2 * m, np.tile(lo_ws, 2), np.tile(hi_ws, 2), lambda f: flat(f["x_d"]),
                        "references x_1d, x_2d (m)"),
        ObservationTerm("xdot_d", 2 * m, -reach, reach, lambda f: flat(f["xdot_d"]), "reference velocities (m/s)"),
        ObservationTerm("error", 2 * m, -reach, reach, lambda f: flat(f["x_d"] - f["ee"]),
                        "tracking errors x_d - x (m)"),
        ObservationTerm("min_distance_arm1", a, np.zeros(a), np.full(a, 5.0), lambda f: f["d"].min(axis=-1),
                        "per key point of arm 1: distance to the nearest key point of arm 2 (m)"),
        ObservationTerm("min_distance_arm2", b, np.zeros(b), np.full(b, 5.0), lambda f: f["d"].min(axis=-2),
                        "per key point of arm 2: distance to the nearest key point of arm 1 (m)"),
        *(in_flight if max_delay else ()),
    ])
