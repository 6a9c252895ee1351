"""evaluate/scenarios.py: the PyBullet frames of a run (Fig. 11-style snapshots and the animation's), taken
at the asked instants with the targets drawn, and refused requests."""

import numpy as np
import pytest
from frames import target_pixels

from evaluate.scenarios import run_scenario


def test_frames_are_taken_at_the_asked_instants_and_show_the_targets():
    result = run_scenario("baxter", "circles_right_first", "qp", duration=0.5, solution_error=False,
                          snapshot_times=(0.0, 0.25, 0.5), video_fps=10)
    frames = result.frames
    assert sorted(frames["snapshots"]) == [0.0, 0.25, 0.5]
    assert len(frames["video"]) == 6  # t = 0, 0.1, ..., 0.5
    assert not np.array_equal(frames["snapshots"][0.0], frames["snapshots"][0.5])  # the arms moved
    arm1, arm2 = target_pixels(frames["snapshots"][0.0])
    assert arm1 > 3 and arm2 > 3


def test_no_frames_unless_asked_and_bad_requests_are_refused():
    assert run_scenario("modular", "regulation", "qp", duration=0.05, solution_error=False).frames is None
    with pytest.raises(ValueError, match="snapshot_times"):
        run_scenario("baxter", "circles", "qp", duration=0.5, snapshot_times=(1.0,))
    with pytest.raises(ValueError, match="video_fps"):
        run_scenario("baxter", "circles", "qp", duration=0.5, video_fps=-1)


@pytest.mark.parametrize("above, below", [(0.2, 0.3), (0.4, 0.1)])
def test_limit_and_speed_excesses_are_measured_on_either_side(above, below):
    """Synthetic traces with known answers: a joint ``above`` past its upper limit at one tick and another
    ``below`` past its lower one at another give the larger; a speed 0.5 above the limit in the negative
    direction counts as 0.5; the steady error is the mean over the last 20% of the run only."""
    from dualarm_env import get_robot
    from evaluate.scenarios import _metrics

    spec = get_robot("modular")
    lower, upper, qdot_max = spec.limits
    ticks, dt = 10, 0.1
    q = np.tile((lower + upper) / 2, (ticks, 1))
    q[3, 0], q[6, 1] = upper[0] + above, lower[1] - below
    qdot = np.zeros((ticks, spec.n))
    qdot[5, 2] = -(qdot_max[2] + 0.5)
    error = np.column_stack([np.arange(ticks, dtype=float), np.full(ticks, 0.5)])
    traces = {"t": dt * np.arange(1, ticks + 1), "error": error, "min_distance": np.linspace(0.2, 0.3, ticks),
              "q": q, "qdot": qdot, "residual": np.zeros(ticks), "solution_error": np.zeros(ticks),
              "slack": np.zeros(ticks), "step_time": np.full(ticks, 1e-4)}
    m = _metrics(spec, "tracking", "qp", ticks * dt, 0.0, traces, dt)
    assert m["joint_limit_violation_rad"] == pytest.approx(max(above, below))
    assert m["velocity_limit_violation_rad_s"] == pytest.approx(0.5)
    assert m["max_joint_speed_rad_s"] == pytest.approx(qdot_max[2] + 0.5)
    assert m["steady_state_error_m"] == pytest.approx([8.0, 0.5])  # t = 0.8, 0.9, 1.0: errors 7, 8, 9
    assert m["min_distance_m"] == pytest.approx(0.2)
