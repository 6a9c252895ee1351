"""evaluate/agents/rl_benchmark.py: evaluating one robot keeps the file's others, on the same seeds and tasks."""

import json

import numpy as np
import pytest


def test_evaluating_one_robot_keeps_the_others_in_the_json(tmp_path):
    """--envs with --json: the file's other robots stay (same evaluation seeds), this robot's are replaced."""
    from evaluate.agents.rl_benchmark import merge_kept

    def part(env, group, value):
        return {"rows": [{"env": env, "kind": "agent", "group": group, "return": value, "return_lo": None}],
                "runs": [{"env": env, "group": group, "eval_returns": [value]}],
                "planners": [{"env": env, "group": "planner rnn", "eval_returns": [value]}]}

    earlier = {"evaluation_seeds": [1, 2], "task_split": "eval", **{k: a + b for (k, a), b in zip(
        part("dualarm/Baxter-v0", "ppo / shield rnn", 5.0).items(),
        part("dualarm/Modular-v0", "ppo / shield rnn", 1.0).values())},
        "provenance": {"dualarm/Baxter-v0": {"commit": "old"}, "dualarm/Modular-v0": {"commit": "old"}}}
    path = tmp_path / "rl_benchmark.json"
    path.write_text(json.dumps(earlier))
    new = {"evaluation_seeds": [1, 2], "task_split": "eval", "metrics": [],
           **part("dualarm/Modular-v0", "ppo / shield rnn", 2.0), "provenance": {"dualarm/Modular-v0": {"commit": "new"}}}
    merged = merge_kept(new, path, ["dualarm/Modular-v0"])
    assert merged["provenance"] == {"dualarm/Baxter-v0": {"commit": "old"}, "dualarm/Modular-v0": {"commit": "new"}}
    assert [(r["env"], r["return"]) for r in merged["rows"]] == [("dualarm/Baxter-v0", 5.0), ("dualarm/Modular-v0", 2.0)]
    assert np.isnan(merged["rows"][0]["return_lo"])  # null read back as NaN, as --from-json does
    assert {(r["env"], r["eval_returns"][0]) for r in merged["runs"] + merged["planners"]} == {
        ("dualarm/Baxter-v0", 5.0), ("dualarm/Modular-v0", 2.0)}
    with pytest.raises(ValueError, match="other seeds"):
        merge_kept({**new, "evaluation_seeds": [3]}, path, ["dualarm/Modular-v0"])
    with pytest.raises(ValueError, match="task_split='eval' tasks, these on 'train'"):  # other tasks, same seeds
        merge_kept({**new, "task_split": "train"}, path, ["dualarm/Modular-v0"])
    path.write_text(json.dumps({key: value for key, value in earlier.items() if key != "task_split"}))
    with pytest.raises(ValueError, match="task_split='train' tasks"):  # a file from before the split
        merge_kept(new, path, ["dualarm/Modular-v0"])
    assert merge_kept(new, tmp_path / "none.json", ["dualarm/Modular-v0"]) is new
