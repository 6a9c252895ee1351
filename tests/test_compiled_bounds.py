"""A bound contributor written in one file (this one: a joint-acceleration limit) runs compiled in the
single env's fast path and in the batched vector env's filter (planners/compiled_bounds.py), and keeps its
bound there."""

import warnings

import numpy as np
import pytest
from numba import njit
from test_vector import rollout_against_envs

from dualarm_env import DualArmEnv, get_robot
from dualarm_env.filters import register_filter
from dualarm_env.vector import DualArmVectorEnv, make_vector_env
from planners import CompiledBounds, Shield
from planners.compiled_bounds import bounds_kernel, bounds_pack, narrow_all
from planners.recipes import is_shield_recipe

pytestmark = pytest.mark.xdist_group("compiled_bounds")  # one worker compiles the kernels with this part

ACCELERATION = 40.0  # rad/s^2: 0.08 rad/s per 2 ms substep


@bounds_kernel("step")
@njit(cache=True)
def _acceleration_kernel(pack, q, last, has_last, lb, ub):
    """|qdot - last| <= step per joint; where that misses [lb, ub] the box stays (safety first), reduced to
    its point nearest the reachable interval."""
    if not has_last:
        return
    for j in range(q.shape[0]):
        lo, hi = last[j] - pack[j].step, last[j] + pack[j].step
        if hi < lb[j]:
            ub[j] = lb[j]
        elif lo > ub[j]:
            lb[j] = ub[j]
        else:
            lb[j], ub[j] = max(lb[j], lo), min(ub[j], hi)


class JointAccelerationLimit(CompiledBounds):
    """Consecutive commands differ by at most a dt per joint (kinematic mode too, unlike MotorLimit)."""

    kernel = _acceleration_kernel

    def __init__(self, robot, acceleration):
        super().__init__(robot.n)
        self.acceleration = np.broadcast_to(np.asarray(acceleration, dtype=float), (robot.n,)).copy()

    def pack(self, dt):
        return bounds_pack(_acceleration_kernel, self.acceleration.shape[0], step=self.acceleration * dt)


def _accelerated(robot, dt=None, **options):
    return Shield(robot, "rnn", dt=dt, extra=(JointAccelerationLimit(robot, ACCELERATION),), **options)


register_filter("rnn_acceleration_limited", _accelerated, overwrite=True)


@pytest.mark.parametrize("robot", ["modular", "baxter"])
def test_the_added_part_is_compiled_in_both_paths(robot):
    shield = _accelerated(get_robot(robot), dt=2e-3)
    assert is_shield_recipe(shield.builder, body=True) and shield._lengths is not None
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*falls back", category=UserWarning)
        env = make_vector_env(2, robot=robot, shield="rnn_acceleration_limited")
    assert isinstance(env, DualArmVectorEnv) and env.filter is not None
    assert any(pack.dtype.names[0] == _acceleration_kernel.bounds_tag for pack in env.filter.bounds)
    env.close()


def _largest_change(shield, robot="modular", steps=40):
    """The largest per-joint change between consecutive commands, in units of a dt, over bang-bang actions."""
    env = DualArmEnv(robot=robot, shield=shield, terminate_on_violation=False, control_dt=0.002)  # one substep
    env.reset(seed=3)
    substeps, dt = env.n_substeps, env.physics_dt
    worst, previous = 0.0, env.qdot
    for t in range(steps):
        action = np.full(env.action_space.shape, 1.0 if t % 2 else -1.0)
        env.step(action)
        worst = max(worst, float(np.max(np.abs(env.qdot - previous) / (substeps * ACCELERATION * dt))))
        previous = env.qdot
    env.close()
    return worst


def test_the_bound_holds_in_the_single_env_and_without_it_the_actions_break_it():
    assert _largest_change("rnn_acceleration_limited") <= 1.0 + 1e-9
    assert _largest_change("rnn") > 10.0


def test_the_contributors_path_runs_the_same_kernel():
    """CompiledBounds.apply/narrow_box (the uncompiled recipe's path) give the kernel's box."""
    robot = get_robot("baxter")
    part = JointAccelerationLimit(robot, np.linspace(5, 50, robot.n))
    rng = np.random.default_rng(0)
    state = robot.kinematics.state(np.array(robot.nominal_q))
    for _ in range(50):
        lb, ub = -rng.uniform(0, 2, robot.n), rng.uniform(0, 2, robot.n)
        last = rng.uniform(-3, 3, robot.n)
        part.set_last(last)
        got_lb, got_ub = lb.copy(), ub.copy()
        assert part.narrow_box(state, 2e-3, got_lb, got_ub)
        step = part.acceleration * 2e-3
        want_lb = np.where(last + step < lb, lb, np.where(last - step > ub, ub, np.maximum(lb, last - step)))
        want_ub = np.where(last + step < lb, lb, np.where(last - step > ub, ub, np.minimum(ub, last + step)))
        np.testing.assert_array_equal(got_lb, want_lb)
        np.testing.assert_array_equal(got_ub, want_ub)
        assert np.all(got_lb <= got_ub)
    part.set_last(None)
    got_lb, got_ub = lb.copy(), ub.copy()
    narrow_all((part.pack(2e-3),), state.q, part.last, part.has_last, got_lb, got_ub)
    np.testing.assert_array_equal(got_lb, lb)  # no last command yet: no bound


@pytest.mark.parametrize("robot", ["modular", "baxter"])
def test_the_batched_env_gives_what_dual_arm_envs_give(robot):
    seen = rollout_against_envs(robot, "rnn_acceleration_limited", True, "alternating", 30, num_envs=3)
    assert seen["active"] > 0


def test_a_pack_names_its_fields():
    with pytest.raises(ValueError, match="takes the fields"):
        bounds_pack(_acceleration_kernel, 8, rate=1.0)
    with pytest.raises(ValueError, match="one per joint"):
        bounds_pack(_acceleration_kernel, 8, step=np.ones(3))
    with pytest.raises(ValueError, match="registered"):
        bounds_pack(njit(lambda pack, q, last, has_last, lb, ub: None), 8, step=1.0)
    with pytest.raises(ValueError, match="identifiers"):
        bounds_kernel("not a name")
