"""evaluate/agents/tables.py: the README's marked tables."""

import pytest


def test_readme_tables_are_rewritten_between_their_markers_only(tmp_path):
    """--readme: each env's block gets that env's summary table; the text around it, another env's block
    and a file without markers stay as they were; a block without its end marker is an error."""
    from evaluate.agents.tables import summary_table, update_readme

    def row(env, group, kind, ret):
        return {"env": env, "group": group, "kind": kind, "runs": 3, "steps_per_run": 1000, "return": ret,
                "return_lo": ret - 1, "return_hi": ret + 1, "success": 0.5, "collisions": 0.0,
                "joint_limit_violations": 0.0, "train_collisions_total": 2, "train_joint_limit_violations_total": 3,
                "train_violating_episode_fraction": 0.1, "wall_time": 600.0}

    rows = [row("dualarm/Modular-v0", "planner rnn", "planner", 200.0), row("dualarm/Modular-v0", "ppo", "agent", 150.0)]
    readme = tmp_path / "README.md"
    before = "# Title\n\ntext above\n<!-- agents table dualarm/Modular-v0 -->\n| old | table |\n<!-- /agents table -->\n"
    after = "text below\n<!-- agents table dualarm/Baxter-v0 -->\n| kept |\n<!-- /agents table -->\n"
    readme.write_text(before + after)
    assert update_readme(readme, rows) == ["dualarm/Modular-v0"]
    text = readme.read_text()
    table = "\n".join(summary_table(rows, "dualarm/Modular-v0")[2:])
    assert text == before.replace("| old | table |", table) + after
    assert "| ppo | 3 | 1,000 | 150.0 [149.0, 151.0] | 0.75 |" in text
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    assert update_readme(plain, rows) == [] and plain.read_text() == "no markers\n"
    plain.write_text("<!-- agents table dualarm/Modular-v0 -->\n| open |\n")
    with pytest.raises(ValueError, match="agents table"):
        update_readme(plain, rows)


def test_the_caption_names_each_envs_task_split_and_tasks_from_the_data(tmp_path):
    """agents.md's caption: per env the task, split and number of tasks its data records, "not recorded"
    for what the data lacks (never a fixed task)."""
    from evaluate.agents.tables import write_tables

    rows = [{"env": env, "group": "planner rnn", "kind": "planner", "runs": 1, "episodes": 3,
             "ci_over": "tasks", "return": 1.0} for env in ("dualarm/Modular-v1", "dualarm/Baxter-v0")]
    data = {"evaluation_seeds": [7, 8, 9], "task_split": "eval",
            "tasks": [{"env": "dualarm/Modular-v1", "task": "random_within_reach", "reach_excess": [0.0]}]}
    write_tables(rows, [], tmp_path, data=data)
    caption = next(line for line in (tmp_path / "agents.md").read_text().splitlines()
                   if line.startswith("Deterministic rollouts"))
    assert ("dualarm/Baxter-v0: task not recorded, split eval, 3 tasks (reset seeds 7-9); "
            "dualarm/Modular-v1: task random_within_reach, split eval, 3 tasks (reset seeds 7-9)") in caption
    assert "`random`" not in caption
    write_tables(rows, [], tmp_path)
    caption = (tmp_path / "agents.md").read_text()
    assert "; dualarm/Modular-v1: task not recorded, split not recorded)" in caption


def test_a_group_whose_curve_still_rises_or_falls_is_marked_in_both_tables():
    """A group whose late rise has an interval above 0 carries "rising" on its steps (summary table) and its
    return (headline), one whose interval lies below 0 "falling"; one whose interval spans 0, or that has no
    curve, nothing."""
    from evaluate.agents.tables import headline_table, summary_table

    def row(group, kind, rise_lo, rise_hi):
        return {"env": "E", "group": group, "kind": kind, "runs": 3, "steps_per_run": 1000, "return": 100.0,
                "return_lo": 99.0, "return_hi": 101.0, "success": 0.5, "collisions": 0.0, "joint_limit_violations": 0.0,
                "train_violating_episode_fraction": 0.1, "wall_time": 600.0, "late_eval_rise": None if rise_lo is None else (rise_lo + rise_hi) / 2,
                "late_eval_rise_lo": rise_lo, "late_eval_rise_hi": rise_hi}

    rows = [row("planner rnn", "planner", None, None),
            row("up", "agent", 0.5, 4.0), row("flat", "agent", -0.5, 4.0), row("falling", "agent", -4.0, -0.5)]
    from evaluate.agents.tables import trend

    for lo, hi in ((0.0, 2.0), (-2.0, 0.0), (None, None), (float("nan"), float("nan")), (0.5, float("nan"))):
        assert trend(row("edge", "agent", lo, hi)) == "", (lo, hi)  # an end at 0, or no curve: no mark
    assert trend({"group": "bc", "kind": "agent"}) == ""  # no late_eval_rise keys at all
    summary = {line.split(" | ")[0][2:]: line.split(" | ") for line in summary_table(rows, "E")[4:]}
    assert summary["up"][2] == "1,000, rising" and summary["falling"][2] == "1,000, falling"
    assert summary["flat"][2] == "1,000" and summary["planner rnn"][2] == "-"
    headline = {line.split(" | ")[0][2:]: line.split(" | ") for line in headline_table(rows, "E")[2:]}
    assert headline["up"][2] == "100.0 [99.0, 101.0] (rising)" and headline["flat"][2] == "100.0 [99.0, 101.0]"
    assert headline["falling"][2] == "100.0 [99.0, 101.0] (falling)"
    assert headline["planner rnn"][2] == "100.0 [99.0, 101.0]"
