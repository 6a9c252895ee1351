"""evaluate/agents/rl_benchmark.py: evaluating one robot keeps the file's others, each with the tasks it was evaluated on; a grid evaluated in parts keeps its runs; evaluation env keys round-trip."""

import json

import numpy as np


def test_evaluating_one_robot_keeps_the_others_in_the_json(tmp_path):
    """--envs with --json: the file's other robots stay with their evaluation seeds and split, this robot's are
    replaced."""
    from evaluate.agents.rl_benchmark import evaluated_on, merge_kept, settings_of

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
    assert merged["evaluation_seeds"] == [1, 2] and merged["task_split"] == "eval"  # shared by both envs
    # another env on other tasks: each keeps what it was evaluated on, the top-level keys go
    other = merge_kept({**new, "evaluation_seeds": [3], "task_split": "train",
                        "tasks": [{"env": "dualarm/Modular-v0", "task": "random", "evaluation_seeds": [3],
                                   "task_split": "train"}]}, path, ["dualarm/Modular-v0"])
    assert "evaluation_seeds" not in other and "task_split" not in other
    assert settings_of(other, "dualarm/Baxter-v0") == {"task_split": "eval", "evaluation_seeds": [1, 2],
                                                       "reference": "planner rnn"}
    assert settings_of(other, "dualarm/Modular-v0") == {"task_split": "train", "evaluation_seeds": [3],
                                                        "reference": "planner rnn"}
    assert evaluated_on(other, "dualarm/Baxter-v0") == "task not recorded, split eval, 2 tasks (reset seeds 1-2)"
    assert evaluated_on(other, "dualarm/Modular-v0") == "task random, split train, 1 tasks (reset seeds 3-3)"
    path.write_text(json.dumps({key: value for key, value in earlier.items() if key != "task_split"}))
    old = merge_kept(new, path, ["dualarm/Modular-v0"])  # a file from before the split: its envs on "train"
    assert settings_of(old, "dualarm/Baxter-v0")["task_split"] == "train" and "task_split" not in old
    assert merge_kept(new, tmp_path / "none.json", ["dualarm/Modular-v0"]) is new


def test_keep_runs_pools_a_grid_evaluated_in_parts(tmp_path, capsys):
    """--keep-runs: the file's runs of the evaluated env that this evaluation lacks stay (their folders may be
    gone), one evaluated again replaces its record, other seeds of the same group stay; tasks must match."""
    import pytest

    from evaluate.agents.rl_benchmark import merge_kept

    env = "dualarm/Modular-v1"

    def run(group, seed, value):
        return {"env": env, "group": group, "seed": seed, "eval_returns": [value]}

    settings = {"evaluation_seeds": [1, 2], "task_split": "eval"}
    earlier = {**settings, "rows": [], "planners": [], "tasks": [{"env": env, **settings}],
               "runs": [run("ppo / shield rnn", 0, 1.0), run("ppo / shield rnn", 1, 2.0), run("sac", 0, 3.0)],
               "provenance": {env: {"commit": "old"}}}
    path = tmp_path / "grid.json"
    path.write_text(json.dumps(earlier))
    new = {**settings, "metrics": [], "rows": [], "planners": [], "tasks": [{"env": env, **settings}],
           "runs": [run("ppo / shield rnn", 1, 9.0), run("ppo / shield rnn", 2, 4.0)], "provenance": {env: {"commit": "new"}}}
    merged = merge_kept(new, path, [env], keep_runs=True)
    assert sorted((r["group"], r["seed"], r["eval_returns"][0]) for r in merged["runs"]) == [
        ("ppo / shield rnn", 0, 1.0), ("ppo / shield rnn", 1, 9.0), ("ppo / shield rnn", 2, 4.0), ("sac", 0, 3.0)]
    assert "2 earlier run(s)" in capsys.readouterr().out  # seed 0 and sac
    assert [r["seed"] for r in merge_kept(new, path, [env])["runs"]] == [1, 2]  # without it: this evaluation only
    other = {**new, "evaluation_seeds": [1, 3], "tasks": [{"env": env, "task_split": "eval", "evaluation_seeds": [1, 3]}]}
    with pytest.raises(ValueError, match=r"--keep-runs: dualarm/Modular-v1's earlier runs .* seeds \[1, 2\].*\[1, 3\]"):
        merge_kept(other, path, [env], keep_runs=True)


def test_an_evaluation_env_s_key_gives_back_its_arguments():
    """env_of inverts env_key for values with commas, brackets, nulls and nested lists."""
    import pytest

    from evaluate.agents.rollouts import env_key, env_of

    for on in ({"mode": "dynamic"}, {"payload_mass": [0.5, 1.0], "physics": "mujoco"}, {"control_delay": None},
               {"effort_scale": [[0.5, 1.0], 2]}, {}):
        assert env_of(env_key("dualarm/Baxter-v1", on)) == ("dualarm/Baxter-v1", on)
    with pytest.raises(ValueError, match="not an evaluation env's key"):
        env_of("dualarm/Baxter-v1[mode=dynamic")


def test_a_planner_s_group_gives_back_its_planner_and_shield():
    """planner_of_group inverts planner_group (Row.shielded reads a planner row's shield from it)."""
    import pytest

    from evaluate.agents.records import Row
    from evaluate.agents.rollouts import planner_group, planner_of_group

    for spec, want in (("rnn", ("rnn", "none")), ("qp+shield", ("qp", "rnn")), ("my_qp+shield", ("my_qp", "rnn"))):
        assert planner_of_group(planner_group(spec)) == want
        assert Row("dualarm/Baxter-v1", "planner", planner_group(spec), 1, 1, "tasks", []).shielded == (want[1] != "none")
    with pytest.raises(ValueError, match="not a planner's group"):
        planner_of_group("ppo / shield rnn")


def remade_from(data: dict, folder):
    """``data`` as --from-json remakes it (its rows and comparisons from its records)."""
    from evaluate.agents.rl_benchmark import write_data
    from evaluate.agents.rows import remade

    write_data(data, [folder / "source.json"])
    return remade(folder / "source.json")


def test_a_grid_file_joins_the_benchmark_file_with_from_json(tmp_path, monkeypatch, capsys):
    """``--from-json GRID --json BENCHMARK``: the grid's envs join the benchmark file's, which keep their rows,
    records, tasks and provenance as they were; joining again changes nothing; a missing --json file joins
    nothing; the CLI writes the join to --json and refuses an --out whose file is the grid's own."""
    import shutil
    from pathlib import Path

    import pytest

    from evaluate.agents import cli
    from evaluate.agents.rl_benchmark import read_data, settings_of, strict, write_data
    from evaluate.agents.rows import remade

    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    grid_file, bench_file = tmp_path / "grid.json", tmp_path / "bench.json"
    shutil.copy(results / "grids" / "tracks_crossing.json", grid_file)
    full = read_data(results / "rl_benchmark.json")  # the benchmark's file cut to two groups of each env (quicker)
    kept = {"planner rnn", "ppo / shield none", "ppo / shield rnn"}
    small = {**full, **{key: [r for r in full[key] if r["group"] in kept] for key in ("rows", "runs", "planners")},
             "comparisons": []}
    write_data(remade_from(small, tmp_path), [bench_file])
    benchmark = read_data(bench_file)
    grid_envs = {r["env"] for r in read_data(grid_file)["runs"]}
    envs = {r["env"] for r in benchmark["rows"]} - grid_envs  # the benchmark's own envs
    joined = remade(grid_file, bench_file)
    assert {r["env"] for r in joined["rows"]} == envs | grid_envs and envs

    def part(data, env):
        return json.dumps(strict({key: [r for r in data[key] if r["env"] == env]
                                  for key in ("rows", "runs", "planners")}), sort_keys=True)

    for env in envs:
        assert part(joined, env) == part(benchmark, env), env
        assert strict(joined["provenance"][env]) == strict(benchmark["provenance"][env])  # nulls as NaN: compare strict
        assert settings_of(joined, env) == settings_of(benchmark, env)  # its own split and seeds, in its entry
        task = next(t for t in joined["tasks"] if t["env"] == env)
        assert task.items() >= next(t for t in benchmark["tasks"] if t["env"] == env).items()
    alone = remade(grid_file)
    for env in grid_envs:
        assert part(joined, env) == part(alone, env)
    assert part(remade(grid_file, tmp_path / "missing.json"), next(iter(grid_envs))) == part(alone, next(iter(grid_envs)))
    write_data(joined, [bench_file])
    again = remade(grid_file, bench_file)  # the grid joined twice: its envs replaced, not doubled
    assert all(part(again, env) == part(joined, env) for env in envs | grid_envs)
    assert len(again["runs"]) == len(joined["runs"]) and len(again["tasks"]) == len(joined["tasks"])
    assert {c["env"] for c in joined["comparisons"]} == envs | grid_envs
    # the CLI: the join goes to --json (and --out); an --out whose rl_benchmark.json is the grid's is refused
    from evaluate.agents import evaluation

    for figure in ("learning_curves", "return_vs_violations", "aggregates", "per_task_figure"):
        monkeypatch.setattr(evaluation, figure, lambda *args, **kwargs: None)  # the tables, no figures: the wiring
    write_data(benchmark, [bench_file])
    cli.main(["--from-json", str(grid_file), "--json", str(bench_file), "--out", str(tmp_path / "out")])
    assert {r["env"] for r in read_data(bench_file)["rows"]} == envs | grid_envs
    assert {r["env"] for r in read_data(tmp_path / "out" / "rl_benchmark.json")["rows"]} == envs | grid_envs
    capsys.readouterr()
    own = tmp_path / "own"
    own.mkdir()
    shutil.copy(grid_file, own / "rl_benchmark.json")
    with pytest.raises(SystemExit):
        cli.main(["--from-json", str(own / "rl_benchmark.json"), "--json", str(bench_file), "--out", str(own)])
    assert "give another --out" in capsys.readouterr().err
    assert (own / "rl_benchmark.json").read_bytes() == grid_file.read_bytes()
