"""evaluate/agents/rows.py on synthetic records with known answers: the run (training seed) is the unit of a
group's row, the paired difference to the planner is per seed, the comparisons resample each group's runs,
a planner is one run with intervals over tasks, and a file without per-run values keeps its pooled values."""

import math

import numpy as np
import pytest

pytest.importorskip("rliable")

from evaluate.agents import metrics, rl_benchmark, statistics, tables
from evaluate.agents.rows import restat

ENV = "dualarm/Modular-v0"
TASKS = 50


def planner_returns(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(150.0, 250.0, TASKS)


def record(group: str, seed: int, returns, **extra) -> dict:
    """A run's record as rl_benchmark.json holds it (every per-task list, training numbers)."""
    returns = np.asarray(returns, dtype=float)
    per_task = {key: [0.0] * len(returns) for key in metrics.PER_TASK}
    per_task.update({"eval_returns": returns.tolist(), "eval_success": [1.0] * len(returns),
                     "eval_shield_relative_corrections": [float("nan")] * len(returns)})
    return {"env": ENV, "group": group, "run": f"runs/{group}/s{seed}", "seed": seed, "train_violations": 0.0,
            "train_violations_per_1k_episodes": 0.0, "train_violating_episodes": 0.0,
            "train_violating_episode_fraction": 0.0, "wall_time": 60.0, "train_collisions": 0.0,
            "train_joint_limit_violations": 0.0, "timesteps": 1000.0, "late_eval_return": 1.0, "late_eval_rise": 0.0,
            "command": "python -m train --seed SEED", **per_task, **extra}


def data_of(runs, planner) -> dict:
    per_task = {key: [0.0] * len(planner) for key in metrics.PER_TASK}
    per_task.update({"eval_returns": list(planner), "eval_success": [1.0] * len(planner),
                     "eval_shield_relative_corrections": [float("nan")] * len(planner)})
    return {"evaluation_seeds": list(range(len(planner))), "rows": [], "runs": runs,
            "planners": [{"env": ENV, "group": metrics.REFERENCE, **per_task}], "tasks": []}


def row_of(data, group):
    return next(r for r in restat(data)["rows"] if r["group"] == group)


def test_seeds_that_differ_consistently_across_tasks_get_an_interval_as_wide_as_their_spread():
    """Three seeds whose returns sit 60 apart on every task (plus task noise): each run's own effect is in
    all of its 50 episodes, so the interval of the group's mean must span the seeds (in effect their range,
    with 3 runs). An interval that resamples the runs per episode (episodes as rliable's tasks) averages the
    seed effect out over 50 columns and is several times narrower."""
    rng = np.random.default_rng(1)
    tasks = rng.uniform(100.0, 200.0, TASKS)
    offsets = [-60.0, 0.0, 60.0]
    runs = [record("ppo / shield rnn", s, tasks + offsets[s] + rng.normal(0.0, 5.0, TASKS)) for s in range(3)]
    row = row_of(data_of(runs, planner_returns()), "ppo / shield rnn")
    means = [float(np.mean(r["eval_returns"])) for r in runs]
    for key in ("return", "return_mean"):
        assert row[f"{key}_hi"] - row[f"{key}_lo"] > 100.0, key  # the seeds' spread is 120
    assert row["return_mean_lo"] == pytest.approx(min(means)) and row["return_mean_hi"] == pytest.approx(max(means))
    assert row["ci_over"] == "runs" and row["seeds"] == [0, 1, 2]
    np.testing.assert_allclose(row["run_means"], means)
    assert row["return_mean"] == pytest.approx(np.mean(means))
    assert row["return"] == pytest.approx(np.mean(means))  # the IQM of 3 runs trims none of them


def test_one_run_has_no_interval_over_runs():
    runs = [record("sac / shield rnn", 0, planner_returns(3))]
    row = row_of(data_of(runs, planner_returns()), "sac / shield rnn")
    assert row["runs"] == 1 and row["return"] == pytest.approx(np.mean(planner_returns(3)))
    assert math.isnan(row["return_lo"]) and math.isnan(row["return_vs_rnn_lo"])


def test_paired_difference_is_per_seed_then_over_seeds():
    """Run s = planner + c_s on every task: d_s = c_s exactly, the group's difference is mean(c) and its
    interval spans the seeds' c (averaging the seeds first and bootstrapping over tasks would give a
    zero-width interval at mean(c))."""
    planner = planner_returns()
    c = [-30.0, -10.0, -2.0]
    runs = [record("ppo / shield rnn / residual x0.1", s, planner + c[s]) for s in range(3)]
    row = row_of(data_of(runs, planner), "ppo / shield rnn / residual x0.1")
    np.testing.assert_allclose(row["return_vs_rnn_runs"], c)
    assert row["return_vs_rnn"] == pytest.approx(np.mean(c))
    assert row["return_vs_rnn_lo"] == pytest.approx(min(c)) and row["return_vs_rnn_hi"] == pytest.approx(max(c))
    assert row["poi_vs_rnn"] == 0.0  # no seed above the planner
    np.testing.assert_allclose(statistics.paired_per_seed(np.stack([planner + x for x in c]), planner), c)


def test_comparisons_between_groups_resample_each_groups_runs():
    """Separated groups: the difference's interval excludes 0 and P(X > Y) is 1 throughout; overlapping
    groups: the interval contains 0."""
    planner = planner_returns()
    shielded = [record("ppo / shield rnn", s, planner - 20.0 + 5.0 * s) for s in range(3)]
    unshielded = [record("ppo / shield none", s, planner - 100.0 + 5.0 * s) for s in range(3)]
    early = [record("ppo / shield rnn / ends at error > 0.3 m", s, planner - 30.0 + 20.0 * s) for s in range(3)]
    comparisons = restat(data_of(shielded + unshielded + early, planner))["comparisons"]
    by_pair = {(c["x"], c["y"]): c for c in comparisons}
    shield = by_pair["ppo / shield rnn", "ppo / shield none"]
    assert shield["difference"] == pytest.approx(80.0) and shield["difference_lo"] > 0
    assert (shield["probability_of_improvement"], shield["probability_of_improvement_lo"]) == (1.0, 1.0)
    overlap = by_pair["ppo / shield rnn / ends at error > 0.3 m", "ppo / shield rnn"]
    assert overlap["difference"] == pytest.approx(5.0)
    assert overlap["difference_lo"] < 0 < overlap["difference_hi"]
    assert ("sac / shield rnn", "sac / shield none") not in by_pair  # only pairs the file has


def test_planner_rows_are_one_run_with_intervals_over_tasks():
    planner = planner_returns()
    rows = restat(data_of([], planner))["rows"]
    (row,) = rows
    assert row["ci_over"] == "tasks" and row["runs"] == 1 and row["seeds"] == []
    assert row["return"] == row["return_mean"] == pytest.approx(planner.mean())
    assert row["return_lo"] < planner.mean() < row["return_hi"]
    assert (row["return_vs_rnn"], row["return_vs_rnn_lo"], row["return_vs_rnn_hi"]) == (0.0, 0.0, 0.0)


def test_training_cost_rate_is_cumulative_cost_over_cumulative_steps():
    """Safety Gym's cost rate per run (violating steps' costs / steps), the group's mean over runs; a run
    without env steps (imitation only) has none."""
    assert statistics.cost_rate({"train_violations": 30.0, "timesteps": 1000.0}) == pytest.approx(0.03)
    assert math.isnan(statistics.cost_rate({"train_violations": 0.0, "timesteps": 0.0}))
    planner = planner_returns()
    runs = [record("ppo / shield none", 0, planner, train_violations=30.0, timesteps=1000.0,
                   train_violating_episode_fraction=0.2),
            record("ppo / shield none", 1, planner, train_violations=10.0, timesteps=2000.0,
                   train_violating_episode_fraction=0.4)]
    row = row_of(data_of(runs, planner), "ppo / shield none")
    assert row["train_cost_rate"] == pytest.approx((0.03 + 0.005) / 2)
    assert row["train_violating_episode_fraction"] == pytest.approx(0.3)
    assert row["shielded"] is False


def test_a_file_without_per_run_values_keeps_the_pooled_value_and_marks_the_unmeasured():
    """A record without a metric's per-task list: the row keeps the stored pooled value (no interval,
    listed in ``pooled``, starred in the table); a metric no evaluation stored is NaN, listed in
    ``not_measured`` and shown as not measured."""
    planner = planner_returns()
    old = [key for key in metrics.PER_TASK if key not in ("eval_returns", "eval_success", "eval_final_errors",
                                                          "eval_final_clearances", "eval_final_joint_margins")]
    runs = [{k: v for k, v in record("ppo / shield rnn", s, planner - 10.0 * s).items() if k not in old}
            for s in range(3)]
    data = data_of(runs, planner)
    data["rows"] = [{"env": ENV, "group": "ppo / shield rnn", "collisions": 0.25, "shield_interventions": 0.4}]
    restated = restat(data)
    row = next(r for r in restated["rows"] if r["group"] == "ppo / shield rnn")
    assert row["collisions"] == 0.25 and math.isnan(row["collisions_lo"]) and "collisions" in row["pooled"]
    assert {"cost", "shield_relative_correction"} <= set(row["not_measured"]) and math.isnan(row["cost"])
    line = next(x for x in tables.summary_table(restated["rows"], ENV) if x.startswith("| ppo / shield rnn |"))
    cells = line.split(" | ")
    assert cells[tables.SUMMARY_HEADER.index("eval. cost / ep")] == metrics.NOT_MEASURED
    assert cells[tables.SUMMARY_HEADER.index("shield: active steps / rel. correction")] == f"0.40* / {metrics.NOT_MEASURED}"
    again = restat(rl_benchmark.loose(rl_benchmark.strict(restated)))  # remaking the rows from the remade file
    assert next(r for r in again["rows"] if r["group"] == "ppo / shield rnn")["collisions"] == 0.25


def methods_record(method, seed: int, returns) -> dict:
    """A run's record as a new evaluation writes it: its method's fields beside its label."""
    from evaluate.agents.records import method_fields

    return {**record(method.label, seed, returns), "method": method_fields(method)}


def test_every_comparison_is_made_whatever_the_methods_labels_say(monkeypatch):
    """Groups and comparisons are keyed by the methods' fields: with every label renamed, each of
    COMPARISONS is still made, named by the new labels, with the same numbers; the shielded test reads the
    shield field."""
    from evaluate.agents.rows import COMPARISONS
    from train.methods import Method

    planner = planner_returns()
    methods = list(dict.fromkeys(m for pair in COMPARISONS for m in (pair.x, pair.y)))
    runs = [methods_record(m, s, planner - 10.0 * i + 3.0 * s) for i, m in enumerate(methods) for s in range(3)]
    before = restat(data_of(runs, planner))
    label = Method.label.fget
    monkeypatch.setattr(Method, "label", property(lambda self: f"renamed <{label(self).upper()}>"))
    after = restat(data_of(runs, planner))
    assert len(after["comparisons"]) == len(COMPARISONS) == len(before["comparisons"])
    assert [(c["x"], c["y"]) for c in after["comparisons"]] == [(p.x.label, p.y.label) for p in COMPARISONS]
    for old, new in zip(before["comparisons"], after["comparisons"]):
        assert new["difference"] == old["difference"] and new["question"] == old["question"]
    rows = {r["group"]: r for r in after["rows"] if r["kind"] == "agent"}
    assert {g: r["shielded"] for g, r in rows.items()} == {m.label: m.shield != "none" for m in methods}


def test_a_daqp_run_and_a_qp_run_are_one_group():
    """"daqp" is an alias of the solver "qp": an old file's ``shield daqp`` record (label only) and a new
    ``shield qp`` record (fields) land in one row of both runs, whose runs' records name the group too."""
    from train.methods import Method

    planner = planner_returns()
    runs = [record("ppo / shield daqp", 0, planner - 5.0), methods_record(Method("ppo", "qp"), 1, planner + 5.0),
            methods_record(Method("ppo", "daqp"), 2, planner)]
    restated = restat(data_of(runs, planner))
    agents = [r for r in restated["rows"] if r["kind"] == "agent"]
    assert [(r["group"], r["runs"], r["seeds"], r["shielded"]) for r in agents] == [("ppo / shield qp", 3, [0, 1, 2], True)]
    assert {r["group"] for r in restated["runs"]} == {"ppo / shield qp"}
    again = restat(rl_benchmark.loose(rl_benchmark.strict(restated)))  # the file read back: its nulls as NaN
    assert [(r["group"], r["runs"]) for r in again["rows"] if r["kind"] == "agent"] == [("ppo / shield qp", 3)]


def test_a_tuned_grid_compares_its_methods_by_family():
    """One group per method family, each with its own tuned knobs (episode end, residual scale): the family
    pairs are made (the shield against PPO whatever their episode ends; the residual at its tuned scale
    against shielded PPO), numbered from those groups' runs; none of the fixed-knob pairs is."""
    from evaluate.agents.rows import FAMILY_COMPARISONS

    planner = planner_returns()
    groups = {"ppo / shield none / ends at error > 0.6 m": -100.0, "ppo / shield rnn / ends at error > 0.3 m": -20.0,
              "ppo / shield rnn / residual x0.02 / ends at error > 0.3 m": -18.0, "ppo / shield none / lagrangian": -60.0}
    runs = [record(group, s, planner + offset + 5.0 * s) for group, offset in groups.items() for s in range(3)]
    comparisons = restat(data_of(runs, planner))["comparisons"]
    by_question = {c["question"]: c for c in comparisons}
    assert set(by_question) == {"the shield (PPO)", "PPO-Lagrangian against PPO", "the shield against the Lagrangian (PPO)",
                                "the planner as the base of shielded PPO (residual)"}
    assert set(by_question) <= {pair.question for pair in FAMILY_COMPARISONS}
    shield = by_question["the shield (PPO)"]
    assert (shield["x"], shield["y"]) == ("ppo / shield rnn / ends at error > 0.3 m", "ppo / shield none / ends at error > 0.6 m")
    assert shield["difference"] == pytest.approx(80.0) and shield["difference_lo"] > 0
    residual = by_question["the planner as the base of shielded PPO (residual)"]
    assert residual["difference"] == pytest.approx(2.0) and residual["difference_lo"] < 0 < residual["difference_hi"]


def test_a_file_remade_from_its_own_rows_keeps_one_row_per_tuned_group():
    """A tuned knob of many digits (a residual scale of 0.02110834225092233) is rounded in its group's label:
    remaking a file that already holds the rows (``--from-json``) gives the same rows, one per group, and
    the same comparisons, not the stored row again beside the remade one."""
    from train.methods import Method

    planner = planner_returns()
    methods = [Method("ppo", "rnn", residual=True, residual_scale=0.02110834225092233, max_tracking_error=0.3),
               Method("ppo", "rnn")]
    runs = [methods_record(m, s, planner - 2.0 * i + 1.0 * s) for i, m in enumerate(methods) for s in range(3)]
    first = restat(data_of(runs, planner))
    again = restat(rl_benchmark.loose(rl_benchmark.strict(first)))
    assert [r["group"] for r in again["rows"]] == [r["group"] for r in first["rows"]]
    assert len(again["rows"]) == 3 and len(again["comparisons"]) == len(first["comparisons"]) == 1


def test_the_written_summary_says_which_differences_hold(tmp_path):
    """summary_text on a tuned grid: the best group by return, each group against the planner and each family
    pair said to hold (interval clear of 0) or not; update_readme writes it into the file's marked block."""
    planner = planner_returns()
    groups = {"ppo / shield none": -100.0, "ppo / shield rnn / ends at error > 0.3 m": -20.0,
              "ppo / shield rnn / residual x0.02 / ends at error > 0.3 m": -18.0}
    runs = [record(group, s, planner + offset + 5.0 * s) for group, offset in groups.items() for s in range(3)]
    data = restat(data_of(runs, planner))
    lines = tables.summary_text(data["rows"], ENV, data["comparisons"])
    assert lines[0].startswith("- Best learned method: **ppo / shield rnn / residual x0.02 / ends at error > 0.3 m**")
    assert lines[0].endswith(": holds.")  # -13 on average, every seed below the planner
    text = "\n".join(lines)
    assert "- the shield (PPO) (ppo / shield rnn / ends at error > 0.3 m against ppo / shield none): +80.0 [" in text
    shield = next(line for line in lines if "the shield (PPO)" in line)
    residual = next(line for line in lines if "(residual)" in line)
    assert shield.endswith(", holds") and residual.endswith(", does not hold")
    assert "  - ppo / shield none: 1 min, 0 violations over 3 runs, 0.0% of episodes" in lines
    assert not any(line.startswith("- Curves at the budget") for line in lines)  # every curve flat
    def moved(change):  # each group's late change's interval; a group not named: flat
        return [{**r, "late_eval_rise_lo": change.get(r["group"], (-1.0, 1.0))[0],
                 "late_eval_rise_hi": change.get(r["group"], (-1.0, 1.0))[1]} for r in data["rows"]]

    def curves(change):
        return next(line for line in tables.summary_text(moved(change), ENV) if line.startswith("- Curves at"))

    shaped, nan = "ppo / shield rnn / ends at error > 0.3 m", float("nan")
    assert curves({"ppo / shield none": (0.5, 2.0), shaped: (-3.0, -0.2)}) == (
        "- Curves at the budget (the training-time evaluation return's change over the last 20% of steps, 95% "
        f"over seeds): rising: ppo / shield none; falling: {shaped}; the other 1 of 3 with a curve flat.")
    assert curves({"ppo / shield none": (0.5, 2.0), shaped: (nan, nan)}).endswith(  # no curve (BC): not counted
        "rising: ppo / shield none; falling: none; the other 1 of 2 with a curve flat.")
    # every violation kind counts: a run that met only body collisions (v1) has its violations in the summary
    runs[0] = {**runs[0], "train_violations": 7.0, "train_violating_episodes": 2.0}
    again = tables.summary_text(restat(data_of(runs, planner))["rows"], ENV)
    assert "  - ppo / shield none: 1 min, 7 violations over 3 runs, 0.0% of episodes" in again
    # a cost method trains through violations (no termination): its count is said to be of steps
    costed = [record("ppo / shield none / lagrangian", s, planner - 50.0) for s in range(3)]
    lines = tables.summary_text(restat(data_of(runs + costed, planner))["rows"], ENV)
    assert ("  - ppo / shield none / lagrangian: 1 min, 0 violations over 3 runs (trained through violations: "
            "each step in one counts), 0.0% of episodes") in lines
    assert "  - ppo / shield none: 1 min, 7 violations over 3 runs, 0.0% of episodes" in lines
    page = tmp_path / "page.md"
    page.write_text(f"# x\n<!-- agents summary {ENV} -->\nold\n<!-- /agents summary -->\nafter\n")
    assert tables.update_readme(page, data["rows"], data["comparisons"]) == [ENV]
    assert page.read_text() == f"# x\n<!-- agents summary {ENV} -->\n" + text + "\n<!-- /agents summary -->\nafter\n"


def test_the_paired_differences_are_to_the_env_s_reference_planner():
    """An env whose tasks entry names 'planner rnn / shield rnn' as its reference: each run's paired
    difference is to that planner's returns (20 below the RNN planner's alone on every task), not to the
    RNN planner alone."""
    planner = planner_returns()
    runs = [record("ppo / shield rnn", s, planner - 10.0 + s) for s in range(3)]
    data = data_of(runs, planner)
    shielded = {**data["planners"][0], "group": "planner rnn / shield rnn",
                "eval_returns": list(planner - 20.0)}
    data = {**data, "planners": data["planners"] + [shielded],
            "tasks": [{"env": ENV, "reference": "planner rnn / shield rnn"}]}
    row = row_of(data, "ppo / shield rnn")
    assert row["return_vs_rnn_runs"] == pytest.approx([10.0, 11.0, 12.0])
    assert row_of({**data, "tasks": []}, "ppo / shield rnn")["return_vs_rnn_runs"] == pytest.approx([-10.0, -9.0, -8.0])
    text = "\n".join(tables.summary_text(restat(data)["rows"], ENV, (), "planner rnn / shield rnn"))
    assert "against planner rnn / shield rnn, paired per seed, +11.0 [" in text
