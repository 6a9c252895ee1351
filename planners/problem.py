"""The velocity-level QP as data, composed from small contributors (planners/contributors.py).

    min  1/2 qdot^T H qdot + c^T qdot + L ||s||_1            (11a), H diagonal, s the tracking slack
    s.t. A qdot + s = b                                       (11b, eq. 3)
         lb <= qdot <= ub                                     (11c, eq. 10)
         G qdot <= h                                          (11d, eq. 7)

A contributor adds bounds, rows or objective terms at one kinematic state; the paper's planner is
``NearestVelocity()`` (the minimum-norm objective) + ``TrackingTask`` + ``EscapeVelocityLimit`` +
``CollisionLimit``, the shield is ``NearestVelocity(a)`` + the two limits (the recipes: recipes.py). Every row is scaled to unit
norm (``eq_scale``/``ineq_scale`` map back to the paper's rows): the feasible set and the optimum are
unchanged, but the RNN's step can then be chosen from the row count (rnn.py) and the slack penalises
task-space residuals in m/s per row.

The slack's penalty is exact (L1): while tracking is feasible and L exceeds the tracking duals
(measured |lambda1| <= ~6 in unit-row scale along the paper's scenarios; L = ``tracking_penalty`` = 10),
the optimum is that of the hard QP, s = 0; otherwise tracking gives way (safety wins). For the RNN it is
a box |lambda1| <= L, so lambda1 cannot wind up when tracking and safety conflict.

The builder owns its buffers: ``build`` allocates nothing per tick, and the ``QPProblem`` it returns is
a view that the next ``build`` overwrites (``problem.copy()`` keeps one).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

from planners.parameters import PlannerParameters, parameters_of

COLLISION_METRICS = ("distance", "squared")


@dataclass
class QPProblem:
    """One tick's QP (module docstring). Inequality rows carry ids in ``range(ineq_size)`` that stay the
    same across ticks (a key-point pair keeps its id), so a solver can warm-start row duals."""

    H: np.ndarray  # (n,) diagonal of the quadratic term
    c: np.ndarray  # (n,) linear term
    lb: np.ndarray  # (n,) bounds
    ub: np.ndarray
    A: np.ndarray  # (me, n) unit-norm equality rows, relaxed by the L1-penalised slack
    b: np.ndarray  # (me,)
    eq_scale: np.ndarray  # (me,) norms of the rows as the contributors stated them (paper scale)
    G: np.ndarray  # (p, n) unit-norm inequality rows
    h: np.ndarray  # (p,)
    ineq_scale: np.ndarray  # (p,)
    ineq_ids: np.ndarray  # (p,) stable row ids
    ineq_size: int  # the id space
    eq_blocks: dict  # label -> slice of the equality rows
    ineq_blocks: dict  # label -> slice of the inequality rows
    tracking_penalty: float  # L
    dt: float  # the control step the problem was built for
    info: dict = field(default_factory=dict)  # what contributors report (tracking errors, distances, ...)

    @property
    def n(self) -> int:
        return self.H.shape[0]

    # names of the paper's planner QP
    @property
    def J(self) -> np.ndarray:
        return self.A

    @property
    def distances(self) -> np.ndarray:
        """(a, b) all key-point distances (from CollisionLimit)."""
        return self.info["distances"]

    @property
    def error(self) -> np.ndarray:
        """(2, m) tracking errors e_i = x_id - x_i (from TrackingTask)."""
        return self.info["error"]

    def residuals(self, qdot: np.ndarray):
        """Equality residual (paper scale) and worst inequality violation (unit rows) of qdot."""
        tracking = (self.b - self.A @ qdot) * self.eq_scale
        violation = float(np.max(self.G @ qdot - self.h, initial=0.0))
        return tracking, violation

    def violation(self, qdot: np.ndarray) -> float:
        """Largest violation of a bound or an inequality row by qdot (0 if it meets them all)."""
        return float(_violation(np.asarray(qdot, dtype=float), self.lb, self.ub, self.G, self.h))

    def copy(self) -> QPProblem:
        """A problem that the builder's next ``build`` does not overwrite."""
        arrays = {k: getattr(self, k).copy() for k in ("H", "c", "lb", "ub", "A", "b", "eq_scale", "G", "h",
                                                       "ineq_scale", "ineq_ids")}
        info = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self.info.items()}
        return replace(self, **arrays, info=info, eq_blocks=dict(self.eq_blocks), ineq_blocks=dict(self.ineq_blocks))


@njit(cache=True)
def _violation(qdot, lb, ub, G, h):
    worst = 0.0
    for j in range(qdot.shape[0]):
        worst = max(worst, lb[j] - qdot[j], qdot[j] - ub[j])
    for i in range(G.shape[0]):
        g = -h[i]
        for j in range(qdot.shape[0]):
            g += G[i, j] * qdot[j]
        worst = max(worst, g)
    return worst


@njit(cache=True)
def _clear(H, c, lb, ub):
    H[:] = 0.0
    c[:] = 0.0
    lb[:] = -np.inf
    ub[:] = np.inf


def _cannot_tell(state, dt, lb, ub) -> bool:
    return False


@njit(cache=True)
def _clear_box(lb, ub):
    lb[:] = -np.inf
    ub[:] = np.inf


@njit(cache=True)
def _min(x):
    return x.min()


class ProblemBuilder:
    """Composes a QPProblem from contributors at a kinematic state (see contributors.py for the protocol).

    Contributors run in phase order (bounds, then rows, then objective terms; stable within a phase):
    row screening reads the final bounds.
    """

    def __init__(self, n: int, contributors, tracking_penalty: float = 10.0):
        if not (np.isfinite(tracking_penalty) and tracking_penalty > 0):
            raise ValueError(f"tracking_penalty must be positive, got {tracking_penalty!r}")
        self.n = n
        self.contributors = sorted(contributors, key=lambda c: c.phase)
        self._applies = [c.apply for c in self.contributors]
        if not any(c.phase == OBJECTIVE for c in self.contributors):
            raise ValueError("a QP needs an objective term with positive curvature, e.g. NearestVelocity()")
        self.tracking_penalty = float(tracking_penalty)
        eq = sum(c.eq_capacity for c in self.contributors)
        ineq = sum(c.ineq_capacity for c in self.contributors)
        self.H, self.c = np.zeros(n), np.zeros(n)
        self.lb, self.ub = np.full(n, -np.inf), np.full(n, np.inf)
        self.A, self.b, self.eq_scale = np.zeros((eq, n)), np.zeros(eq), np.ones(eq)
        self.G, self.h, self.ineq_scale = np.zeros((ineq, n)), np.zeros(ineq), np.ones(ineq)
        self.ineq_ids = np.zeros(ineq, dtype=np.int64)
        self.ineq_size = ineq
        self.eq_count = self.ineq_count = self.id_offset = 0
        self.eq_blocks, self.ineq_blocks, self.info = {}, {}, {}
        self._problem: QPProblem | None = None
        # the fast path (box_if_free): its own box, so that the last problem's bounds stay as they were
        # (a contributor that is not a Contributor subclass need not answer: it cannot tell, False)
        objectives = [c for c in self.contributors if c.phase == OBJECTIVE]
        self._narrows = [getattr(c, "narrow_box", _cannot_tell) for c in self.contributors if c.phase != OBJECTIVE]
        self._box_objective = objectives[0] if len(objectives) == 1 and hasattr(objectives[0], "box_optimum") else None
        self._box_lb, self._box_ub = np.zeros(n), np.zeros(n)

    def build(self, state, dt: float) -> QPProblem:
        """The QP at ``state`` (a DualArmState) for a control step ``dt`` (s)."""
        _clear(self.H, self.c, self.lb, self.ub)
        self.eq_count = self.ineq_count = self.id_offset = 0
        for apply in self._applies:
            apply(self, state, dt)
        if not _min(self.H) > 0:
            raise ValueError("the objective's quadratic term must be positive on every joint")
        me, p, problem = self.eq_count, self.ineq_count, self._problem
        if problem is None or problem.A.shape[0] != me or problem.G.shape[0] != p:  # new views only on a new shape
            problem = self._problem = QPProblem(
                self.H, self.c, self.lb, self.ub, self.A[:me], self.b[:me], self.eq_scale[:me], self.G[:p], self.h[:p],
                self.ineq_scale[:p], self.ineq_ids[:p], self.ineq_size, self.eq_blocks,
                self.ineq_blocks, self.tracking_penalty, dt, self.info)
        problem.dt = dt
        return problem

    def box_if_free(self, state, dt: float, out) -> bool:
        """The QP's optimum when it is a box alone, without composing it: each bound contributor narrows the
        box as ``apply`` would, each row contributor says whether any of its rows can bind there
        (``Contributor.narrow_box``; CollisionLimit: the certified pre-screen of eq. 7's pairs, then the
        exact screen of the pairs it keeps), and the one objective term gives its minimiser over the box
        (``box_optimum``; NearestVelocity: clip of its target). True: the optimum is in ``out``; False: some
        row may bind (or a contributor cannot tell), build the problem."""
        lb, ub = self._box_lb, self._box_ub
        _clear_box(lb, ub)
        for narrow in self._narrows:
            if not narrow(state, dt, lb, ub):
                return False
        return self._box_objective is not None and self._box_objective.box_optimum(lb, ub, out)

    def get(self, kind):
        """The first contributor of type ``kind`` (e.g. the TrackingTask, to set its target)."""
        for contributor in self.contributors:
            if isinstance(contributor, kind):
                return contributor
        raise KeyError(f"no {kind.__name__} in this problem")

    # used by contributors -------------------------------------------------------------------------
    def add_eq_block(self, label: str, count: int, views: bool = True):
        """Claim ``count`` equality rows: returns views (A, b, scale) to fill with unit-norm rows (or,
        with ``views=False``, the row index to fill the full buffers from)."""
        start = self.eq_count
        self.eq_count += count
        self.eq_blocks[label] = slice(start, self.eq_count)
        if not views:
            return start
        return self.A[start:self.eq_count], self.b[start:self.eq_count], self.eq_scale[start:self.eq_count]

    def ineq_space(self, capacity: int):
        """Views (G, h, scale, ids) with room for up to ``capacity`` inequality rows; ids are local."""
        start = self.ineq_count
        return (self.G[start:start + capacity], self.h[start:start + capacity],
                self.ineq_scale[start:start + capacity], self.ineq_ids[start:start + capacity])

    def commit_ineq(self, label: str, count: int, capacity: int, ids_global: bool = False):
        """Keep the first ``count`` rows written into ``ineq_space``; their ids become global (add
        ``id_offset``) unless the contributor wrote global ids already (the numba fast path, which
        fills the full buffers from ``ineq_count`` on)."""
        start = self.ineq_count
        if not ids_global:
            self.ineq_ids[start:start + count] += self.id_offset
        self.ineq_count += count
        self.id_offset += capacity
        self.ineq_blocks[label] = slice(start, self.ineq_count)


BOUNDS, ROWS, OBJECTIVE = 0, 1, 2  # contributor phases


class Contributor:
    """Base class: override ``apply``; set ``phase`` and the capacities."""

    phase = ROWS
    eq_capacity = 0
    ineq_capacity = 0

    def apply(self, builder, state, dt: float) -> None:
        raise NotImplementedError

    def narrow_box(self, state, dt: float, lb, ub) -> bool:
        """The fast path's question: narrow [lb, ub] as ``apply`` would narrow the bounds and say whether
        nothing else this contributor adds can bind at ``state`` (True), so that the QP is a box. The
        default, False, is always right: compose the full problem."""
        return False

    def box_optimum(self, lb, ub, out) -> bool:
        """An objective term alone over the box [lb, ub]: write its minimiser to ``out`` (True), or False
        if it cannot tell (the default)."""
        return False


@dataclass(frozen=True)
class ProblemSettings:
    """The paper's parameters plus our documented choices, for the planner's and the shield's QPs."""

    params: PlannerParameters | None = None  # None: the paper's defaults (``ProblemSettings.of(robot)``: its own)
    collision_metric: str = "distance"
    tracking_penalty: float = 10.0
    screen: bool = True

    def __post_init__(self):
        if self.params is None:  # also what ProblemSettings(robot.planner) gives, robot.planner being deprecated
            object.__setattr__(self, "params", PlannerParameters())
        if self.collision_metric not in COLLISION_METRICS:
            raise ValueError(f"collision_metric must be one of {COLLISION_METRICS}, got {self.collision_metric!r}")
        p = self.params
        for name in ("k", "K", "alpha", "epsilon"):
            if not getattr(p, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(p, name)!r}")
        if not 0 < p.rho <= 1:
            raise ValueError(f"rho must be in (0, 1], got {p.rho!r}")
        if not self.tracking_penalty > 0:
            raise ValueError(f"tracking_penalty must be positive, got {self.tracking_penalty!r}")

    @classmethod
    def of(cls, robot, **choices) -> ProblemSettings:
        """The robot's planner parameters (``planners.parameters_of``) with these ``choices``."""
        return cls(parameters_of(robot).planner, **choices)
