"""Can Baxter's circles be tracked continuously inside the paper's limits with D kept? A reachability search.

    python scripts/baxter_continuation.py --time 3.14 --samples 12 [--reading paper|current] [--seed 0]

For configurations sampled at one instant (both hands exactly on their targets, every key-point pair
>= D, inside the paper's limits: SLSQP from random starts), the search runs backward to t = 0 and
forward to --until over layers every --step seconds. A layer keeps the configurations reachable from
the previous one: within qdot_max * step of a parent in every joint, hands on target, pairs >= D, and the
straight segment from the parent clear of D at its quarter points. Several branches per parent (the
parent itself and random anchors inside its reach as the IK's preference) keep the redundancy explored;
at most --branches survive a layer. Each sample reports the span [t_back, t_forward] it reaches: a span
that cannot be extended is a dead end of every branch found, evidence (not a proof) that the paper's local,
continuous scheme cannot get through there, whatever its objective.

``--give-way EPS`` lets each hand be up to EPS from its target: the least EPS whose spans reach --until
is the least tracking departure that lets a continuous motion through.

``--reading paper``: the left hand tracks x_1d (the paper's theta_1(0) fits the left arm);
``current``: the right hand tracks x_1d (the ``circles_right_first`` scenario).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import minimize

from dualarm_env.robots import get_robot

OMEGA, CENTRE, RADIUS = 0.5, np.array([0.4, 0.0, 1.0]), 0.15


def references(reading: str):
    """(t -> (2, 3) hand targets in robot arm order [right, left])."""
    def x1(t):  # the paper's x_1d
        return CENTRE + RADIUS * np.array([-np.cos(OMEGA * t), -np.sin(OMEGA * t), 0.0])

    def x2(t):
        return 2 * CENTRE - x1(t)

    if reading == "paper":
        return lambda t: np.stack([x2(t), x1(t)])
    return lambda t: np.stack([x1(t), x2(t)])


class Search:
    def __init__(self, reading: str, step: float, branches: int, tries: int, seed: int, give_way: float = 0.0):
        self.robot = get_robot("baxter")
        self.k = self.robot.kinematics
        self.lo, self.hi, self.vmax = self.robot.limits
        self.D = self.robot.safety_distance
        self.target = references(reading)
        self.step, self.branches, self.tries = step, branches, tries
        self.rng = np.random.default_rng(seed)
        self.give_way = give_way  # m: how far each hand may be from its target (0: exactly on it)

    def ik(self, x, start, anchor, parent=None):
        """A configuration with the hands at x, pairs >= D, inside the limits (and the parent's reach)."""
        lo, hi = self.lo + 0.01, self.hi - 0.01
        if parent is not None:
            lo, hi = np.maximum(lo, parent - self.vmax * self.step), np.minimum(hi, parent + self.vmax * self.step)
        if self.give_way > 0:
            hands = {"type": "ineq", "fun": lambda z: self.give_way ** 2 - np.sum((self.k.state(z).ee - x) ** 2, axis=1)}
        else:
            hands = {"type": "eq", "fun": lambda z: (self.k.state(z).ee - x).ravel()}
        cons = [hands, {"type": "ineq", "fun": lambda z: self.k.state(z).pair_distances().ravel() - self.D}]
        res = minimize(lambda z: np.sum((z - anchor) ** 2), np.clip(start, lo, hi), method="SLSQP",
                       bounds=list(zip(lo, hi)), constraints=cons, options={"maxiter": 200, "ftol": 1e-9})
        s = self.k.state(res.x)
        ok = (np.linalg.norm(s.ee - x, axis=1).max() < self.give_way + 1e-4
              and s.pair_distances().min() >= self.D - 1e-4)
        return res.x if ok else None

    def clear_segment(self, a, b) -> bool:
        return all(self.k.state(a + f * (b - a)).pair_distances().min() >= self.D for f in (0.25, 0.5, 0.75))

    def reach(self, q, t, direction: int, limit: float):
        """Layers from (t, q) toward ``limit``; returns the last time reached, that layer, and one path
        [(t, q), ...] from q to a configuration of that layer (in time order of the search)."""
        layer, history = [q], [[(q, -1)]]
        while (limit - t) * direction > 1e-9:
            t_next = t + direction * self.step
            x, new = self.target(t_next), []
            for index, parent in enumerate(layer):
                for j in range(self.tries):
                    anchor = parent if j == 0 else parent + self.rng.uniform(-1, 1, parent.shape) * self.vmax * self.step
                    z = self.ik(x, parent, anchor, parent)
                    if z is None or any(np.abs(z - n).max() < 0.02 for n, _ in new) or not self.clear_segment(parent, z):
                        continue
                    new.append((z, index))
            if not new:
                break
            if len(new) > self.branches:
                new = [new[i] for i in self.rng.choice(len(new), self.branches, replace=False)]
            history.append(new)
            layer, t = [z for z, _ in new], t_next
        path, index = [], 0
        for depth in range(len(history) - 1, -1, -1):  # back from the last layer's first configuration
            z, parent = history[depth][index]
            path.append((t - direction * self.step * (len(history) - 1 - depth), z))
            index = parent
        return t, layer, path[::-1]

    def sample(self, t):
        while True:
            z = self.ik(self.target(t), self.rng.uniform(self.lo, self.hi), self.rng.uniform(self.lo, self.hi))
            if z is not None:
                return z


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--time", type=float, default=np.pi, help="instant the samples are drawn at (s)")
    p.add_argument("--samples", type=int, default=8)
    p.add_argument("--until", type=float, default=20.0, help="forward horizon (s)")
    p.add_argument("--step", type=float, default=0.1, help="layer spacing (s)")
    p.add_argument("--branches", type=int, default=6, help="configurations kept per layer")
    p.add_argument("--tries", type=int, default=3, help="IK solves per parent and layer")
    p.add_argument("--reading", choices=("paper", "current"), default="paper")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--give-way", type=float, default=0.0,
                   help="m each hand may be from its target (0: exactly on it); the least that lets a span reach "
                        "--until is the least tracking departure a continuous motion needs")
    p.add_argument("--save", help="save one path of each sample, rows [t, q...], to PREFIX_{i}.npy")
    a = p.parse_args(argv)
    if not (0 <= a.time <= a.until) or a.step <= 0 or a.samples < 1 or a.branches < 1 or a.tries < 1:
        p.error("need 0 <= --time <= --until, --step > 0 and positive --samples, --branches, --tries")
    if not (0 <= a.give_way < 1):
        p.error("--give-way must be in [0, 1) m")
    search = Search(a.reading, a.step, a.branches, a.tries, a.seed, a.give_way)
    start = time.time()
    for i in range(1, a.samples + 1):
        q = search.sample(a.time)
        back, _, back_path = search.reach(q, a.time, -1, 0.0)
        forward, _, forward_path = search.reach(q, a.time, +1, a.until)
        s = search.k.state(q)
        print(f"sample {i}: reaches [{back:5.2f}, {forward:5.2f}] s; elbows z right/left "
              f"{s.arms[0].key_points[0][2]:.2f}/{s.arms[1].key_points[0][2]:.2f}; q {np.round(q, 2).tolist()} "
              f"({time.time() - start:.0f} s)", flush=True)
        if a.save:  # rows [t, q...] in time order, from t_back to t_forward
            path = back_path[::-1] + forward_path[1:]
            np.save(f"{a.save}_{i}.npy", np.array([np.r_[t, z] for t, z in path]))


if __name__ == "__main__":
    main()
