"""evaluate/paper.py: a run's metrics are what its recorded trajectory measures (recomputed here with numpy from
the joint angles and the scenario's references), the main job is every registered scenario through every
planner plus the paper's noise levels, paper_metrics.json and the table say what the metrics say, and unknown
names are refused before any run."""

import json
import math

import numpy as np
import pytest

from dualarm_env import ROBOTS, DualArmEnv, get_robot
from evaluate import paper
from evaluate.scenarios import CONTROL_DT, SETTLE_FRACTION
from planners import PLANNERS

DURATION = 0.4  # s: 400 ticks; the "after the initial convergence" window starts at 0.2 s, the steady one at 0.32 s


LABELS = {"tracking": "modular two circles, RNN", "regulation": "modular regulation, RNN"}


@pytest.fixture(scope="module", params=["tracking", "regulation"])
def run(request, tmp_path_factory):
    """One short run of a modular scenario through the RNN, as the main job runs it: the two circles (moving
    targets; both arms' errors alike) and the regulation (fixed targets; the arms' errors differ)."""
    spec = paper.RunSpec("modular", request.param, "rnn", DURATION)
    folder = tmp_path_factory.mktemp("paper") / spec.name
    return spec, folder, paper.run_one(spec, folder, figures_on=False)


def test_a_runs_metrics_are_what_its_trajectory_measures(run):
    """From the recorded joint angles and velocities alone: the hands' distances to the scenario's targets
    (forward kinematics, the references at each tick's time), the arms' key-point distances, the joint and
    speed limits; then the metrics' windows and reductions of them."""
    spec, folder, result = run
    traces, metrics = result.traces, result.metrics
    assert json.loads((folder / "metrics.json").read_text()) == json.loads(json.dumps(metrics))
    robot = get_robot("modular")
    q, qdot, t = traces["q"], traces["qdot"], traces["t"]
    ticks = round(DURATION / CONTROL_DT)
    assert q.shape == (ticks, robot.n) and qdot.shape == (ticks, robot.n)
    np.testing.assert_allclose(t, CONTROL_DT * np.arange(1, ticks + 1), atol=1e-9)  # measured after each step

    env = DualArmEnv(robot="modular", task=spec.scenario, mode="kinematic", control_dt=CONTROL_DT,
                     physics_dt=CONTROL_DT, terminate_on_violation=False)
    env.reset(seed=0)
    targets = np.array([env.reference(ti)[0] for ti in t])  # (T, 2, m)
    env.close()
    hands, keys = robot.kinematics.points(q)  # (T, 2, 3), (T, 2, a, 3)
    error = np.linalg.norm(targets - hands[:, :, list(robot.task_axes)], axis=2)  # (T, 2)
    np.testing.assert_allclose(traces["error"], error, atol=1e-9)
    assert spec.scenario == "tracking" or np.abs(error[:, 0] - error[:, 1]).min() > 1e-6  # which arm is which
    pairs = np.linalg.norm(keys[:, 0, :, None, :] - keys[:, 1, None, :, :], axis=3)  # every key point of arm 1 to arm 2
    np.testing.assert_allclose(traces["min_distance"], pairs.min(axis=(1, 2)), atol=1e-9)

    settle, after = t >= SETTLE_FRACTION * DURATION, t >= 0.5 * DURATION
    assert settle.sum() == round((1 - SETTLE_FRACTION) * ticks) + 1 and after.sum() == ticks // 2 + 1
    np.testing.assert_allclose(metrics["steady_state_error_m"], error[settle].mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(metrics["max_steady_state_error_m"], error[settle].max(axis=0), atol=1e-12)
    np.testing.assert_allclose(metrics["max_error_after_settle_m"], error[after].max(axis=0), atol=1e-12)
    assert metrics["initial_error_m"] == pytest.approx(error[0].tolist(), abs=1e-12)
    assert metrics["min_distance_m"] == pytest.approx(pairs.min(), abs=1e-12)
    assert metrics["safety_distance_m"] == robot.safety_distance
    lower, upper = np.array(robot.q_lower), np.array(robot.q_upper)
    margin = np.minimum(q - lower, upper - q)  # > 0: inside the limits
    assert metrics["joint_limit_violation_rad"] == pytest.approx(max(0.0, -margin.min()), abs=1e-12)
    speed = np.abs(qdot)
    assert metrics["max_joint_speed_rad_s"] == pytest.approx(speed.max(), abs=1e-12)
    assert metrics["velocity_limit_violation_rad_s"] == pytest.approx(
        max(0.0, (speed - np.array(robot.qdot_max)).max()), abs=1e-12)
    assert metrics["duration_s"] == DURATION and metrics["control_dt_s"] == CONTROL_DT
    assert (metrics["robot"], metrics["scenario"], metrics["planner"], metrics["noise_std_rad_s"]) == (
        "modular", spec.scenario, "rnn", 0.0)
    assert metrics["max_qp_residual"] == pytest.approx(traces["residual"][after].max(), abs=1e-12)
    assert metrics["median_solution_error_rad_s"] == pytest.approx(np.median(traces["solution_error"][after]), abs=1e-12)
    step_us = 1e6 * traces["step_time"]
    assert metrics["step_time_us"]["median"] == pytest.approx(np.median(step_us))
    assert metrics["real_time_factor"] == pytest.approx(CONTROL_DT / traces["step_time"].mean())


def test_the_main_job_is_every_scenario_through_every_planner_and_the_noise_levels():
    """Every registered robot's scenarios x every registered planner, at each scenario's length (or the
    one asked), and the RNN on the modular circles at the paper's four noise covariances."""
    expected = [(robot, name, planner, scenario.duration, 0.0)
                for robot, spec in ROBOTS.items() for name, scenario in spec.scenarios.items() for planner in PLANNERS]
    expected += [("modular", "tracking", "rnn", ROBOTS["modular"].scenarios["tracking"].duration, math.sqrt(c))
                 for c in (2, 10, 20, 50)]
    runs = paper.paper_runs()
    got = [(r.robot, r.scenario, r.planner, r.duration, r.noise) for r in runs]
    assert sorted(got) == sorted(expected) and len(got) == len(expected)
    noisy = [i for i, r in enumerate(runs) if r.noise]  # right after the modular circles' planners, in order
    assert got[noisy[0] - 1][:2] == ("modular", "tracking") and noisy == list(range(noisy[0], noisy[0] + 4))
    assert [r.noise for r in runs if r.noise] == [math.sqrt(c) for c in (2, 10, 20, 50)]
    names = [r.name for r in runs]
    assert len(set(names)) == len(names)
    assert {"modular_tracking_rnn", "modular_tracking_rnn_noise50", "baxter_circles_jmpi"} <= set(names)
    assert paper.RunSpec("modular", "tracking", "rnn", 1.0, math.sqrt(20)).name == "modular_tracking_rnn_noise20"
    assert {r.duration for r in paper.paper_runs(2.5)} == {2.5}
    planners = {(r.robot, r.scenario): set() for r in runs}
    for r in runs:
        planners[r.robot, r.scenario].add(r.planner)
    assert all(found == set(PLANNERS) for found in planners.values())
    assert set(planners) == {(robot, name) for robot, spec in ROBOTS.items() for name in spec.scenarios}


@pytest.mark.parametrize("robot, scenario, planner, match", [
    ("nope", "tracking", "rnn", r"robot must be one of \('modular', 'baxter'.*got 'nope'"),
    ("modular", "circles", "rnn", r"scenario must be one of \('regulation', 'tracking'\) for robot 'modular', got 'circles'"),
    ("modular", "tracking", "nope", r"planner must be one of \('rnn', 'qp', 'jmpi'.*got 'nope'"),
])
def test_unknown_names_are_refused_naming_the_argument_and_the_allowed_values(robot, scenario, planner, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        paper.RunSpec(robot, scenario, planner, 1.0)
    assert not list(tmp_path.iterdir())


def test_paper_metrics_json_holds_every_runs_metrics_the_machine_and_the_definitions(run, tmp_path):
    spec, _, result = run
    machine = {"cpu": "a test", "cores": 2}
    path = tmp_path / "sub" / "paper_metrics.json"
    data = paper.write_paper_metrics({spec.name: result}, path, machine, {"figures": False})
    assert json.loads(path.read_text()) == data
    assert data["runs"] == {spec.name: json.loads(json.dumps(result.metrics))}
    assert data["machine"]["cpu"] == "a test" and "load_average_end" in data["machine"]
    assert "load_average_end" not in machine  # the caller's dict is not changed
    assert (data["settle_fraction"], data["on_target_m"], data["job"]) == (SETTLE_FRACTION, 0.01, {"figures": False})


def test_the_table_marks_a_distance_below_d_a_joint_past_its_limit_and_a_speed_above_its_limit(run):
    """Bold: a smallest distance more than 1 mm below D, a joint more than 1 mrad past its limit, a
    commanded speed above the velocity limit; below those tolerances plain."""
    spec, _, result = run
    base = result.metrics
    d = base["safety_distance_m"]

    def cells(**change):
        (line,) = paper.paper_table({"r": {**base, **change}})[2:]
        return line.split(" | ")

    column = {name: i for i, name in enumerate(paper.paper_table({})[0].split(" | "))}
    distance, excess, speed = (column[k] for k in ("min distance (m) / D", "joint-limit excess (rad)",
                                                    "max commanded speed (rad/s)"))
    assert cells(min_distance_m=d - 0.002)[distance] == f"**{d - 0.002:.4f}** / {d:g}"
    assert cells(min_distance_m=d - 0.0005)[distance] == f"{d - 0.0005:.4f} / {d:g}"
    assert cells(joint_limit_violation_rad=0.0)[excess] == "0"
    assert cells(joint_limit_violation_rad=0.0005)[excess] == "5.0e-04"
    assert cells(joint_limit_violation_rad=0.25)[excess] == "**0.250**"
    assert cells(max_joint_speed_rad_s=2.5, velocity_limit_violation_rad_s=0.1)[speed] == "**2.50**"
    assert cells(max_joint_speed_rad_s=2.5, velocity_limit_violation_rad_s=0.0)[speed] == "2.50"
    assert cells()[0] == f"| {LABELS[spec.scenario]}"
    assert cells(noise_std_rad_s=math.sqrt(50))[0] == f"| {LABELS[spec.scenario]}, noise cov. 50"


def test_each_run_reports_how_deep_an_arm_went_into_the_body():
    """Beyond the paper's scope: the deepest arm-against-body penetration of the run, as an independent
    PyBullet client with the collision model's checked pairs measures it at every tick's joint angles."""
    from body_oracle import BodyOracle

    from dualarm_env.body import collision_model
    from evaluate.scenarios import run_scenario

    result = run_scenario("baxter", "circles", "rnn", duration=0.05, solution_error=False)
    robot = get_robot("baxter")
    oracle = BodyOracle(robot, collision_model(robot).checked)
    depths = [oracle.contacts(q).get("body_collision", 0.0) for q in result.traces["q"]]
    oracle.close()
    assert result.metrics["max_body_penetration_m"] == pytest.approx(max(depths), abs=1e-6)
    assert result.metrics["body_contact_steps"] == sum(d > 0 for d in depths) == 50
    assert 0.01 < max(depths) < 0.1  # the start's right lower forearm is 1.5 cm inside a torso piece
    assert "arm in the body: deepest (cm)" in paper.paper_table({"x": result.metrics})[0]
