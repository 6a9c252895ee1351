"""The safety shield: the nearest joint velocity to a proposed one that keeps the paper's constraints.

    min 1/2 ||qdot - a||^2   s.t.   qdot_r^- <= qdot <= qdot_r^+ (eq. 10),   J_ob qdot <= K D_dis (eq. 7)

composed as ``NearestVelocity(a)`` + ``EscapeVelocityLimit`` + ``CollisionLimit`` (contributors.py) and
handed to any registered solver. It runs at every physics step inside an RL step, so its guarantee
holds in discrete time: with step dt, the sampled d_{k+1} - D ~ (1 - K dt)(d_k - D) and
q_{k+1} - q^+ <= (1 - alpha dt)(q_k - q^+), which stay safe when K dt <= 1 and alpha dt <= 1
(CollisionLimit caps K at 1/dt).

Dynamic mode (PyBullet's velocity motors drive the joints) needs one more assumption, the motor model:
the motors, with the URDF's efforts and gravity compensated, follow a command that changes by at most
a_j dt per physics step (``DynamicSettings.motor_acceleration``, planners/parameters.py: per robot in
``parameters_of(robot).dynamic``, or ``Shield(dynamic=...)``) to within a small tracking error (measured
in tests/test_motor_model.py: below 0.08 rad/s). The shield then
- keeps every command within a_j dt of the previous one (``MotorLimit``), so the motors can follow it;
- lowers the gains so that riding a bound never asks for more than that: alpha_j <= a_j / qdot_max_j, and
  K <= min_j a_j / qdot_max_j (riding d - D = h with J qdot = -K h asks the approach speed
  s = -J qdot to fall at K s <= K sum_j |J_j| qdot_max_j <= sum_j |J_j| a_j, what the reach allows);
- keeps margins for the tracking error: ``DynamicSettings.joint_margin`` inside each limit and
  ``clearance_margin`` on every pair's distance.
The argument covers one binding row at a time; several at once can conflict inside the reach, and then
the least-violating command is used and the step reported infeasible (never seen in the attack tests).

The collision rows span the paper's key points plus spheres that contain every collision shape of each
arm (``RobotSpec.enveloped``, derived from the URDF), each pair of spheres keeping the paper's
clearance delta_d = D - 2 r between their surfaces: while the rows hold, no two links can touch.

The fallback rule: whatever the backend, what leaves ``filter`` meets every bound and collision row it
was given to ``FEASIBILITY_TOL`` (1e-9), or is the least-violating velocity. A solver that is not exact
(the RNN) and misses a row is replaced, for that call, by the exact projection (daqp; counted in
``fallbacks``). ``feasible=False`` means that no velocity keeps every row to ``SAFE_WITHIN`` (1e-6 m/s,
a few nm of distance per step; in dynamic mode ``DynamicSettings.safe_within``, 1e-4 m/s, far below what the
motors' tracking error already moves and the margins absorb): the arms could not be kept safe, and
nothing else. (Rows that ride together can conflict inside the motors' reach by ~1e-6 m/s.)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from dualarm_env.filters import MODES, register_filter
from dualarm_env.robots import RobotSpec
from planners.batch_shield import BatchShield, compilable
from planners.contributors import (
    BodyCollisionLimit,
    CollisionLimit,
    CompiledBounds,
    EscapeVelocityLimit,
    MotorLimit,
    NearestVelocity,
    joint_point_lengths,
)
from planners.parameters import DynamicSettings, parameters_of
from planners.problem import ProblemSettings, QPProblem
from planners.projection import bounds_packs, project_box, row_buffers, shield_constants
from planners.recipes import is_shield_recipe, shield_builder
from planners.solver_registry import is_registered_solver, make_solver, on_solver_registered, solver_names
from planners.solvers import FEASIBILITY_TOL, SAFE_WITHIN, DaqpSolver, Solution


@dataclass(frozen=True, eq=False)  # eq: arrays do not compare to one bool
class ShieldMode:
    """One mode's values of the projection (``Shield.set_mode``), from which the recipe's contributors and the
    compiled pack take theirs: eq. (10)'s joint limits (inside the dynamic mode's ``joint_margin``) and gains,
    eq. (7)'s clearance and the whole-body rows' (``body_clearance``, None without them; both plus the
    dynamic mode's ``clearance_margin``), and the cap on their gains (what the motors can follow)."""

    name: str
    q_lower: np.ndarray
    q_upper: np.ndarray
    alpha: np.ndarray
    clearance: float
    body_clearance: float | None
    max_gain: float


class Shield:
    """Filter joint velocities through the paper's safety constraints (see module docstring).

    ``backend`` is a solver name (``planners.solver_names()``, any qpsolvers backend) or a Solver;
    ``solver_options`` go to it on top of its shield defaults. ``dt`` is the step the filter runs at
    (the env's physics step; taken from the env's FilterState at ``reset(state)`` when not given). ``extra``
    contributors (any further constraint) join the projection QP. ``dynamic``: the dynamic mode's motor
    model and margins (default: the robot's, ``parameters_of(robot).dynamic``); ``motor_scale`` (one number
    or one per joint, in (0, 1]) scales its accelerations for motors weaker than the model's (an env's
    ``effort_scale`` and ``payload``: ``Engine.motor_reach_scale``). ``world``: a whole-body env's
    ``dualarm_env.body.CollisionWorld`` (fixed links, the arms' own pairs, obstacles), kept apart too;
    ``reset(state)`` takes the env's (``FilterState.world``) when the shield was made without one.
    """

    def __init__(self, robot: RobotSpec, backend="rnn", settings: ProblemSettings | None = None,
                 dt: float | None = None, extra=(), mode: str | None = None, deadline: float | None = None,
                 dynamic: DynamicSettings | None = None, world=None, motor_scale=None, **solver_options):
        if dt is not None and not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if deadline is not None and (isinstance(deadline, bool) or not isinstance(deadline, (int, float))
                                     or not (np.isfinite(deadline) and deadline > 0)):
            raise ValueError(f"deadline must be None or a positive number of seconds, got {deadline!r}")
        if mode not in (None, *MODES):
            raise ValueError(f"mode must be None (the env's) or one of {MODES}, got {mode!r}")
        if dynamic is None:
            dynamic = parameters_of(robot).dynamic
        elif not isinstance(dynamic, DynamicSettings):
            raise TypeError(f"dynamic must be None or a DynamicSettings, got {type(dynamic).__name__} {dynamic!r}")
        if motor_scale is not None:  # weaker motors than the model's (the env's model errors): a_j times it
            scale = np.broadcast_to(np.asarray(motor_scale, dtype=float), (robot.n,))
            if not np.all((scale > 0) & (scale <= 1)):
                raise ValueError(f"motor_scale must be in (0, 1] (one number or one per joint), got {motor_scale!r}")
            dynamic = replace(dynamic, motor_acceleration=tuple(dynamic.accelerations(robot.n) * scale))
        self.dynamic = dynamic
        self.robot = robot.enveloped  # the paper's key points + spheres covering every collision shape
        self.settings = settings or ProblemSettings.of(robot)
        self.solver = make_solver(backend, self.settings, role="shield", **solver_options)
        self.backend = backend if isinstance(backend, str) else self.solver.name
        self.exact = self.solver if self.solver.exact else DaqpSolver()
        self._spec, self._extra = robot, tuple(extra)
        self._motor_gains = np.minimum(self.settings.params.alpha, dynamic.accelerations(robot.n) / robot.limits[2])
        self._limits = robot.limits
        self.mode, self._mode_from_env = None, False
        self.mode_values: ShieldMode | None = None
        self._fast = None  # the compiled fast path's (key, pack, buffers): _fast_path
        self._compose(world)
        if mode is not None:
            self.set_mode(mode)
        self.dt = dt
        self.deadline = deadline
        # measured as calls go (running means), for the deadline's budget: s per RNN iteration, s per exact solve
        self._iteration_cost, self._exact_cost = 1e-6, 2e-4
        self._warmed = False
        self.fallbacks = self.infeasible = self.calls = self.deadline_fallbacks = 0
        self._warm: Solution | None = None
        self._last_command: np.ndarray | None = None

    def _compose(self, world):
        """The projection QP's builder for ``world`` (None: arm against arm only), in the current mode."""
        self.world = world
        self._builders: dict = {}  # mode name -> the projection QP made with that mode's values
        self._use(self._builder(None))
        # every part compiled (no extra contributors but CompiledBounds): its fast path is one compiled call
        recipe = is_shield_recipe(self.builder, body=True)
        self._lengths = tuple(map(joint_point_lengths, self.kinematics.arms)) if recipe else None
        self._clearance = self.collision.clearance
        if self.mode is not None:
            mode, self.mode = self.mode, None
            self.set_mode(mode)

    def _builder(self, values: ShieldMode | None):
        """The projection QP with ``values`` (None: the paper's), made once per mode."""
        key = None if values is None else values.name
        if key not in self._builders:
            self._builders[key] = shield_builder(self._spec, self.settings, self.dynamic.accelerations(self._spec.n),
                                                 self._extra, self.world, values)
        return self._builders[key]

    def _use(self, builder):
        """Make ``builder`` the projection QP, its parts the shield's."""
        self.builder = builder
        self.objective, self.limit = builder.get(NearestVelocity), builder.get(EscapeVelocityLimit)
        self.motor, self.collision = builder.get(MotorLimit), builder.get(CollisionLimit)
        self._bounds = [c for c in builder.contributors if isinstance(c, CompiledBounds) and c.uses_last]
        bodies = [c for c in builder.contributors if isinstance(c, BodyCollisionLimit)]
        self.body = bodies[0] if bodies else None
        self._fast = None  # the compiled fast path's pack is the builder's

    @property
    def kinematics(self):
        """The kinematics the shield evaluates (the env shares its per-substep evaluation)."""
        return self.robot.kinematics

    @property
    def K(self) -> float:
        """The collision gain at the shield's step: min(K, 1/dt)."""
        return self.collision.K if self.dt is None else self.collision.gain(self.dt)

    def set_mode(self, mode: str):
        """"kinematic": the paper's bounds and gains. "dynamic": the command must also be reachable by the
        motors in one step (MotorLimit), and alpha_j <= a_j / qdot_max_j, K <= min_j a_j / qdot_max_j."""
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if mode == self.mode:
            return
        # a mode is a value: its contributors are made with its values once, and switching selects them
        self.mode, self.mode_values = mode, self._mode_values(mode)
        self._use(self._builder(self.mode_values))

    def _mode_values(self, mode: str) -> ShieldMode:
        dynamic = mode == "dynamic"
        lower, upper, _ = self._limits
        margin = self.dynamic.joint_margin if dynamic else 0.0
        extra = self.dynamic.clearance_margin if dynamic else 0.0
        alpha = np.broadcast_to(self._motor_gains if dynamic else self.settings.params.alpha, lower.shape).copy()
        return ShieldMode(mode, lower + margin, upper - margin, alpha, self._clearance + extra,
                          None if self.body is None else self.world.clearance + extra,
                          float(self._motor_gains.min()) if dynamic else np.inf)

    def reset(self, state=None):
        """Forget the warm start; ``state`` (a ``dualarm_env.filters.FilterState``, what the env hands its
        filter) fixes the physics step and the mode where they were not given."""
        if state is not None:
            if self.dt is None:  # a FilterState's dt, or an env's physics_dt (the protocol before FilterState)
                self.dt = getattr(state, "dt", None) or state.physics_dt
            world = getattr(state, "world", None)
            if world is not None and world is not self.world:  # the env's whole body: its rows join the QP
                self._compose(world)
                self._warmed = False
            if self.mode is None or self._mode_from_env:
                self.set_mode(state.mode)
                self._mode_from_env = True
        self._warm = None
        self._last_command = None
        self.solver.reset()
        if not self._warmed and self.dt is not None:
            self._warm_up(np.array(self.robot.nominal_q, dtype=float))

    def _warm_up(self, q):
        """Run every path of a call once at q (every collision pair as a row, cold and warm-started, then the
        fast path), so that nothing a first call loads or compiles (numba caches, daqp's workspace: 3-30 ms)
        lands inside the control loop; and measure the exact solve for the deadline's budget. Counters and
        warm starts are left as they were."""
        self._warmed = True
        zeros = np.zeros(q.shape[0])
        counters = self.calls, self.fallbacks, self.infeasible, self.deadline_fallbacks
        screen = self.collision.screen
        self.collision.screen = False  # every pair a row (and no fast path)
        if self.body is not None:
            self.body.screen = False
        try:
            for _ in range(2):
                self.project(q, zeros, None, zeros)
            start = time.perf_counter()
            self.exact.solve(self.problem(q, zeros, zeros))
            self._exact_cost = max(self._exact_cost, time.perf_counter() - start)
        finally:
            self.collision.screen = screen
            if self.body is not None:
                self.body.screen = screen
        self.project(q, zeros, None, zeros)
        self.calls, self.fallbacks, self.infeasible, self.deadline_fallbacks = counters
        self._warm = self._last_command = None
        self.solver.reset()

    def problem(self, q, a=None, qdot=None) -> QPProblem:
        """The projection QP at configuration q (and, in dynamic mode, measured velocity qdot) for action a
        (a view: the next call overwrites it)."""
        if self.dt is None:
            raise ValueError("the shield's dt is unknown: pass dt= or call reset(state) first")
        self._set_velocity(qdot)
        if a is None:
            self.objective.target[:] = 0.0
        elif isinstance(a, np.ndarray) and a.shape == self.objective.target.shape:
            self.objective.target[:] = a  # the hot path (a float array from project)
        else:
            self.objective.set_target(a)
        return self.builder.build(self.kinematics.state(q), self.dt)

    def _box_if_free(self, q, a, out) -> bool:
        """The fast path (``ProblemBuilder.box_if_free``) for the problem ``problem(q, a)`` would build: True
        with its optimum, clip(a), in ``out`` when no row can bind at q (call ``_set_velocity`` first). A
        recipe whose every part is compiled runs it in one compiled call, the batched shield's own
        (projection.project_box), with the whole-body rows at the distances the env's monitor evaluated at q."""
        self.objective.target[:] = a
        state = self.kinematics.state(q)
        if self._lengths is None:
            return self.builder.box_if_free(state, self.dt, out)
        pack, bounds, buffers, no_world = self._fast_path()
        body = self.body  # the whole-body rows at the distances the env's monitor evaluated at q
        dist, exact = no_world if body is None else body.world.shared.at(body.kinematics.state(q))
        (arm1, arm2), last = state.arms, self._last_command
        known = last is not None  # None: no command yet (a kinematic-mode call without qdot)
        return project_box(pack, bounds, state.q, self.objective.target, last if known else np.zeros(q.shape[0]),
                           known, arm1.points,
                           arm1.joint_origins, arm1.joint_axes, arm2.points, arm2.joint_origins, arm2.joint_axes, dist,
                           exact, buffers, out) == 0

    def _fast_path(self):
        """The compiled fast path's pack (``projection.ShieldConstants``, in the current mode, step and screen),
        the bound parts' packs and buffers (the collision limit's screen scratch and the builder's box, as
        the contributors' path)."""
        key = (self.dt, self.collision.screen)
        if self._fast is None or self._fast[0] != key:
            dynamic = self.mode == "dynamic"
            pack = shield_constants(self, self.dynamic.safe_within if dynamic else SAFE_WITHIN,
                                    self.settings.tracking_penalty)
            fresh, c = row_buffers(self), self.collision
            buffers = fresh._replace(lb=self.builder._box_lb, ub=self.builder._box_ub, dist=c.distances, vmax=c._vmax,
                                     s1=c._s1, s2=c._s2, candidates=c._candidates)
            self._fast = (key, pack, bounds_packs(self.builder, self.dt), buffers,
                          (np.zeros((2, 1)), np.zeros(1, dtype=np.bool_)))
        return self._fast[1:]

    def filter(self, state, qdot_nominal):
        """Safe velocity at the env's ``state`` (a FilterState: q, qdot, qdot_max, dt, mode); returns
        (qdot_safe, info) (called by DualArmEnv at every physics substep)."""
        if self.dt is None or self.mode is None:
            self.reset(state)
        return self.project(state.q, qdot_nominal, state.qdot_max, state.qdot)

    def batched(self, num_envs: int, state=None, kinematics=None):
        """This shield compiled for ``num_envs`` sub-envs of the batched vector env (planners/batch_shield.py),
        each with its own warm start, or None when it cannot be compiled (``batch_shield.compilable``).
        ``state`` (a FilterState) fixes the step and the mode as ``reset`` does; ``kinematics`` is the chain
        whose forward pass the env shares with the filter (the robot's envelope)."""
        if state is not None:
            self.reset(state)
        world = getattr(state, "world", None) if state is not None else self.world
        return BatchShield(self, num_envs) if compilable(self, kinematics, world) else None

    def _set_velocity(self, qdot):
        """The bound parts see the last command (in dynamic mode MotorLimit centres the motors' reach on it,
        the velocity they track); the first call after a reset starts from the measured velocity. Centring on
        the measured velocity instead would let a joint that runs ahead of its command drag the next command
        with it."""
        if self._last_command is None and qdot is not None:
            self._last_command = np.array(qdot, dtype=float)
        if self._last_command is None and self.mode == "dynamic":
            raise ValueError("a dynamic-mode shield needs the measured joint velocity: pass qdot=")
        for part in self._bounds:
            part.set_last(self._last_command)

    def _remember(self, qdot):
        if self._last_command is None:
            self._last_command = np.array(qdot, dtype=float)
        else:
            self._last_command[:] = qdot

    def project(self, q, a, qdot_max=None, qdot=None):
        """The constrained nearest velocity to ``a`` at configuration ``q`` (and joint velocity ``qdot``,
        needed in dynamic mode), and what happened."""
        start = time.perf_counter()
        self.calls += 1
        a = np.asarray(a, dtype=float)
        fallback, iterations = False, 0
        self._set_velocity(qdot)
        if self.dt is not None:
            qdot = np.empty(a.shape[0])
            if self._box_if_free(q, a, qdot):  # no row can bind (most calls): the projection is a clip
                correction = _scaled_distance(qdot, a, _ONES if qdot_max is None else qdot_max)
                self._remember(qdot)
                return qdot, {"qdot_safe": qdot, "correction": correction, "active": correction > 1e-6,
                              "feasible": True, "fallback": False, "deadline_fallback": False, "iterations": 0,
                              "rows": 0}
        problem = self.problem(q, a, qdot)
        late = False
        if problem.G.shape[0] == 0:  # no row can bind: the projection onto the box is a clip
            qdot, feasible = _clip(a, problem.lb, problem.ub), True
        else:
            budget = self._budget(start)
            if budget == 0:  # the deadline leaves the RNN no time: the exact projection alone
                qdot, late = None, True
            else:
                qdot, iterations = self._solve_within(problem, budget)
                late = budget is not None and iterations >= budget
            if qdot is None or problem.violation(qdot) > FEASIBILITY_TOL and self.exact is not self.solver:
                fallback = True
                self.fallbacks += 1
                self.deadline_fallbacks += late
                tic = time.perf_counter()
                qdot = self.exact.solve(problem).qdot
                self._exact_cost = 0.9 * self._exact_cost + 0.1 * (time.perf_counter() - tic)
            feasible = problem.violation(qdot) <= (self.dynamic.safe_within if self.mode == "dynamic" else SAFE_WITHIN)
        if not feasible:
            self.infeasible += 1
        self._remember(qdot)
        correction = _scaled_distance(qdot, a, _ONES if qdot_max is None else qdot_max)
        return qdot, {
            "qdot_safe": qdot,
            "correction": correction,
            "active": correction > 1e-6,
            "feasible": bool(feasible),
            "fallback": fallback,
            "deadline_fallback": fallback and late,
            "iterations": iterations,
            "rows": problem.G.shape[0],
        }

    def _budget(self, start: float) -> int | None:
        """RNN iterations that fit before the deadline with an exact solve after them (None: no deadline,
        or an exact backend); 0 when none fit."""
        if self.deadline is None or self.solver.exact:
            return None
        left = self.deadline - (time.perf_counter() - start) - self._exact_cost
        return max(0, int(left / self._iteration_cost))

    def _solve_within(self, problem, budget):
        """The backend's solution (warm-started), at most ``budget`` RNN iterations (None: its own limit)."""
        limit = getattr(self.solver, "max_steps", None)
        if budget is not None and limit is not None:
            self.solver.max_steps = min(limit, budget)
        tic = time.perf_counter()
        try:
            solution = self._warm = self.solver.solve(problem, self._warm)
        finally:
            if limit is not None:
                self.solver.max_steps = limit
        if solution.iterations:
            self._iteration_cost = 0.9 * self._iteration_cost + 0.1 * (time.perf_counter() - tic) / solution.iterations
        return solution.qdot, solution.iterations


_ONES = np.ones(1)


@njit(cache=True)
def _clip(a, lb, ub):
    out = np.empty(a.shape[0])
    for j in range(a.shape[0]):
        out[j] = min(max(a[j], lb[j]), ub[j])
    return out


@njit(cache=True)
def _scaled_distance(x, a, scale):
    """||(x - a) / scale|| (scale of length 1: unscaled)."""
    total = 0.0
    for j in range(x.shape[0]):
        d = (x[j] - a[j]) / scale[j if scale.shape[0] > 1 else 0]
        total += d * d
    return np.sqrt(total)


def make_shield(robot: RobotSpec, backend: str, dt: float | None = None, **options) -> Shield:
    """The shield behind ``gym.make(..., shield=backend)``: a registered solver name (each registers itself
    as a filter in dualarm_env.filters, where the env looks names up)."""
    if not is_registered_solver(backend):
        raise ValueError(f"shield must be None or one of {solver_names(aliases=True)}, got {backend!r}")
    return Shield(robot, backend=backend, dt=dt, **options)


def _register_filter(backend: str):
    """Every registered solver (and alias) is the env's action filter of its name: a Shield with it."""
    def make(robot, dt=None, **options):
        return Shield(robot, backend=backend, dt=dt, **options)

    register_filter(backend, make, overwrite=True)


on_solver_registered(_register_filter)
