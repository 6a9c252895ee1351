"""A bound contributor written in one file (examples/joint_acceleration.py: a joint-acceleration limit) runs
compiled in the single env's fast path and in the batched vector env's filter (planners/compiled_bounds.py),
and keeps its bound there."""

import warnings

import numpy as np
import pytest
from numba import njit
from test_vector import rollout_against_envs

from dualarm_env import DualArmEnv, get_robot
from dualarm_env.filters import register_filter
from dualarm_env.vector import DualArmVectorEnv, make_vector_env
from examples.joint_acceleration import JointAccelerationLimit
from examples.joint_acceleration import acceleration_kernel as _acceleration_kernel
from planners import Shield
from planners.compiled_bounds import bounds_kernel, bounds_pack, narrow_all
from planners.recipes import is_shield_recipe

pytestmark = pytest.mark.xdist_group("compiled_bounds")  # one worker compiles the kernels with this part

ACCELERATION = 40.0  # rad/s^2: 0.08 rad/s per 2 ms substep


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


def test_a_kernel_outside_a_module_file_is_refused():
    """numba caches the shield's compiled path with the kernel's module: one it cannot import again (an
    interpreter's, a notebook cell's) would make that cache unloadable in the next process."""
    cell = {"__name__": "notebook_cell", "njit": njit, "bounds_kernel": bounds_kernel}
    with pytest.raises(ValueError, match="must be defined in a module file"):
        exec("@bounds_kernel('step')\n@njit\ndef k(pack, q, last, has_last, lb, ub):\n    pass\n", cell)  # noqa: S102 (a notebook cell)


def test_the_docs_listing_is_the_example_file():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    page = (root / "docs" / "planners.md").read_text()
    listing = page.split("<!-- file: examples/joint_acceleration.py -->\n```py\n", 1)[1].split("```", 1)[0]
    assert listing == (root / "examples" / "joint_acceleration.py").read_text()
