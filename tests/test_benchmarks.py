"""benchmarks/: each speed benchmark's ``--json`` output, at tiny settings, read back: the keys the README's
tables are made from, the machine record, numbers that agree with each other, and the file's other keys
kept; bad ``--json`` files refused before anything is measured."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

# one worker runs this module, so that its module-scoped benchmark runs (~75 s) are made once, not per worker
pytestmark = pytest.mark.xdist_group("benchmarks")

REPO = Path(__file__).resolve().parents[1]
MODULAR = "dualarm/Modular-v0"
OTHER = {"other": {"kept": [1, 2, 3]}}  # a key some other benchmark wrote


def bench(script, *args, json_path=None, check=True):
    argv = [sys.executable, str(REPO / "benchmarks" / script), *map(str, args)]
    if json_path is not None:
        argv += ["--json", str(json_path)]
    done = subprocess.run(argv, check=False, capture_output=True, text=True, timeout=600, cwd=REPO)
    if check:
        assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.fixture(scope="module")
def speed(tmp_path_factory):
    """One speed.json that the speed benchmarks write into, in turn, at tiny settings; and what each printed."""
    path = tmp_path_factory.mktemp("speed") / "speed.json"
    path.write_text(json.dumps(OTHER))
    printed = {
        "env": bench("env_speed.py", "--steps", 20, "--resets", 2, "--loads", 1, "--envs", MODULAR, json_path=path),
        "planner": bench("planner_speed.py", "--duration", 0.05, "--robots", "modular", json_path=path),
        "shield": bench("shield_speed.py", "--steps", 5, "--modes", "kinematic", "--envs", MODULAR, json_path=path),
        "vector": bench("vector_speed.py", "--num-envs", 3, "--seconds", 0.2, "--warmup", 5, "--envs", MODULAR,
                        "--modes", "dynamic", json_path=path)}  # a row per process: one mode, the one with clients
    return path, json.loads(path.read_text()), {key: done.stdout for key, done in printed.items()}


def table_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def speed_tables():
    """benchmarks/speed_tables.py as a module (a script beside the benchmarks, not a package's)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("speed_tables", REPO / "benchmarks" / "speed_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_each_benchmark_prints_the_tables_its_file_makes_and_names_rows_by_fields(speed):
    """The console shows the markdown tables speed_tables.py makes from what was written (one renderer), and
    every row holds the fields that name it."""
    _, data, printed = speed
    tables = speed_tables()
    for key, out in printed.items():
        made = [line for name, (of, table) in tables.TABLES.items() if of == key for line in table(data[key])]
        assert table_lines(out) == table_lines("\n".join(made)) != [], key
        for (of, section), fields in tables.FIELDS.items():
            if of == key:
                assert all(set(fields) <= set(row) for row in data[key][section].values()), (key, section)


def test_each_benchmark_adds_its_key_and_keeps_the_others(speed):
    _, data, _ = speed
    assert set(data) == {"other", "env", "planner", "shield", "vector"}
    assert data["other"] == OTHER["other"]
    for key in ("env", "planner", "shield", "vector"):
        machine = data[key]["machine"]
        assert machine["cores"] >= 1 and machine["cpu"] and machine["python"]
        assert len(machine["commit"]) == 40 and machine["date"].startswith("20")
        assert machine["load_average_end"] is not None
        assert machine["versions"]["numba"] and machine["versions"]["pybullet"] and machine["versions"]["torch"]


def test_env_speed_records_what_it_was_asked(speed):
    env = speed[1]["env"]
    assert env["settings"] == {"steps": 20, "resets": 2, "loads": 1, "imports": [], "physics": ["pybullet", "mujoco"]}
    assert set(env["ours"]) == {f"{MODULAR} {m}{suffix}" for m in ("kinematic", "dynamic") for suffix in ("", " mujoco")}
    for name, row in env["ours"].items():
        physics = "mujoco" if name.endswith(" mujoco") else "pybullet"
        assert (row["env"], row["mode"], row["physics"]) == (MODULAR, name.split()[1], physics)
        assert row["steps_per_s"] > 0 and row["reset_ms"] > 0 and row["load_ms"] > 0
        assert row["episodes"] == 0  # 20 steps end no 250-step episode of random actions (no collision)


def test_vector_speed_rows_and_ratios(speed):
    vector = speed[1]["vector"]
    assert vector["settings"]["num_envs"] == [1, 3] and vector["settings"]["seconds"] == 0.2
    assert vector["settings"]["warmup_steps"] == 5
    assert vector["settings"]["physics"] == ["pybullet", "mujoco"]
    assert vector["settings"]["modes"] == ["dynamic"]
    names = {f"{MODULAR} dynamic {shield} {n}{suffix}" for shield in ("none", "rnn")
             for n in ("single", "1", "3") for suffix in ("", " mujoco")}
    assert set(vector["rows"]) == names
    rows = vector["rows"]
    for m in ("dynamic",):
        for shield in ("none", "rnn"):
            for physics, suffix in (("pybullet", ""), ("mujoco", " mujoco")):
                single = rows[f"{MODULAR} {m} {shield} single{suffix}"]
                batched = rows[f"{MODULAR} {m} {shield} 3{suffix}"]
                assert (batched["env"], batched["mode"], batched["shield"], batched["physics"]) == (MODULAR, m, shield,
                                                                                                   physics)
                assert not single["compiled"] and batched["compiled"] and batched["num_envs"] == 3
                assert batched["x_single"] == pytest.approx(batched["steps_per_s"] / single["steps_per_s"])
                unshielded = rows[f"{MODULAR} {m} none 3{suffix}"]["steps_per_s"]
                assert batched["x_unshielded"] == pytest.approx(batched["steps_per_s"] / unshielded)
                grown = batched["rss_mb"] - rows[f"{MODULAR} {m} {shield} 1{suffix}"]["rss_mb"]
                assert batched["rss_mb_per_sub_env"] == pytest.approx(grown / 2)
                if physics == "mujoco":  # no PyBullet client at all
                    assert batched["pybullet_clients"] == single["pybullet_clients"] == 0
                else:
                    assert batched["pybullet_clients"] == 3  # dynamic mode: one client per sub-env


def test_train_speed_times_every_path(tmp_path):
    path = tmp_path / "speed.json"
    done = bench("train_speed.py", "--env", MODULAR, "--many-from", "dualarm/Modular-v1", "--algos", "ppo",
                 "--ppo-steps", 600, "--side-by-side", 2, json_path=path)
    entry = json.loads(path.read_text())["train"]
    assert table_lines(done.stdout) == table_lines("\n".join(speed_tables().train_table(entry)))
    rows = entry["rows"]
    pair = rows.pop("ppo batched, many envs, 2 side by side")
    assert (pair["algo"], pair["path"], pair["side_by_side"]) == ("ppo", "batched, many envs", 2)
    assert all((row["algo"], row["path"]) == tuple(name.split(" ", 1)) for name, row in rows.items())
    assert pair["steps_per_s"] == pytest.approx(sum(pair["per_run_steps_per_s"])) and len(pair["per_run_steps_per_s"]) == 2
    assert pair["x_alone"] == pytest.approx(pair["steps_per_s"] / pair["alone_steps_per_s"])
    assert set(rows) == {"ppo dummy", "ppo batched", "ppo batched, many envs"}
    assert rows["ppo dummy"]["n_envs"] == 4 and rows["ppo batched, many envs"]["n_envs"] == 32
    for row in rows.values():
        assert row["steps_per_s"] > 0 and 0 < row["env_share"] < 1 and row["timed_steps"] > 0
    assert rows["ppo dummy"]["x_dummy"] == 1.0


def test_planner_speed_parts_add_up_to_the_tick(speed):
    planner = speed[1]["planner"]
    assert planner["settings"]["duration_s"] == 0.05
    ticks = planner["ticks"]
    assert {t["robot"] for t in ticks} == {"modular"}
    assert {t["scenario"] for t in ticks} == {"regulation", "tracking"}
    assert {"rnn", "jmpi"} <= {t["planner"] for t in ticks}
    for t in ticks:
        parts = sum(t[part]["median"] for part in ("kinematics", "problem", "solver"))
        assert 0 < t["kinematics"]["median"] <= t["kinematics"]["p95"]
        assert parts <= 1.5 * t["tick"]["p95"], t  # the timed parts lie inside the tick
        assert t["tick"]["median"] <= t["tick"]["p95"]


def test_shield_speed_ratios_are_the_ratios_of_its_speeds(speed):
    shield = speed[1]["shield"]
    assert shield["settings"] == {"steps": 5, "modes": ["kinematic"], "imports": [], "vector_envs": 8,
                                  "vector_steps": 10}
    results = shield["results"]
    base = results[f"{MODULAR} kinematic None"]["steps_per_s"]
    assert set(results) == {f"{MODULAR} kinematic {s}" for s in ("None", "rnn", "qp")}
    for key, row in results.items():
        np.testing.assert_allclose(row["x_none"], row["steps_per_s"] / base, rtol=1e-12)
        assert row["violations"] == 0
        if not key.endswith("None"):
            assert row["calls"] > 0 and 0 <= row["fallback_rate"] <= 1 and row["infeasible"] == 0
    from planners.attacks import ATTACKS

    assert set(shield["attacks"]) == {f"{MODULAR} kinematic {name}" for name in ATTACKS}
    for row in shield["attacks"].values():
        assert row["collisions"] == row["limit_violations"] == 0 and row["worst_gap_m"] > -1e-6
    assert set(shield["latency"]) == {f"{MODULAR} kinematic {b} {name}" for b in ("rnn", "qp") for name in ATTACKS}
    for row in shield["latency"].values():
        assert 0 < row["p50_ms"] <= row["p99_ms"] <= row["p999_ms"] <= row["max_ms"]
        assert row["violating_steps"] == 0 and row["calls"] > 0
        assert row["period_ms"] == pytest.approx(2.0) and 0 <= row["over_period_calls"] <= row["calls"]
        assert (row["over_period_calls"] > 0) == (row["max_ms"] > row["period_ms"])
        assert 0 < row["max_cpu_ms"] <= row["max_ms"] + 0.01  # CPU time inside wall-clock time (clock steps)
        assert row["x_unshielded_vector"] == pytest.approx(row["vector_unshielded_s"] / row["vector_shielded_s"])


def test_the_tables_are_made_from_the_file_the_benchmarks_wrote(speed, tmp_path):
    path, data, _ = speed
    readme = tmp_path / "README.md"
    readme.write_text((REPO / "README.md").read_text())
    bench("speed_tables.py", "--json", path, "--readme", readme)
    text = readme.read_text()
    assert data["env"]["machine"]["commit"][:10] in text  # the captions name the measured commit
    rate = data["env"]["ours"][f"{MODULAR} kinematic"]["steps_per_s"]
    assert f"{rate:,.0f}" in text or f"{rate:.0f}" in text
    from planners.attacks import ATTACKS

    performance = tmp_path / "performance.md"
    performance.write_text((REPO / "docs" / "performance.md").read_text())
    bench("speed_tables.py", "--json", path, "--readme", performance)
    cells = [line.split(" | ") for line in performance.read_text().splitlines()]
    latency_rows = {row[3]: row for row in cells if len(row) == 14 and row[1:3] == ["kinematic", "rnn"]}
    assert set(latency_rows) == set(ATTACKS)  # the latency table: a row per attack and backend
    for attack, row in latency_rows.items():
        measured = data["shield"]["latency"][f"{MODULAR} kinematic rnn {attack}"]
        assert row[5] == f"{measured['p99_ms']:.3f}" and row[7] == f"{measured['max_ms']:.2f}"


def test_a_json_file_that_holds_no_json_is_refused_before_measuring(tmp_path):
    path = tmp_path / "speed.json"
    path.write_text("not json")
    done = bench("env_speed.py", "--steps", 20, "--envs", MODULAR, json_path=path, check=False)
    assert done.returncode == 2 and "holds no JSON" in done.stderr
    assert path.read_text() == "not json"  # nothing lost


def test_envelope_cover_counts_the_spheres_it_reports(tmp_path):
    path = tmp_path / "cover.json"
    bench("envelope_cover.py", "--spacings", 1, 0.5, "--robots", "modular", json_path=path)
    data = json.loads(path.read_text())
    assert data["machine"]["cores"] >= 1
    from dualarm_env import get_robot

    rows = data["results"]["modular"]
    assert [row["spacing"] for row in rows] == [1.0, 0.5]
    spheres = get_robot("modular").covering_spheres  # spacing 1 is the robot's own
    assert rows[0]["spheres_per_arm"] == [len(radii) for _, radii in spheres]
    assert rows[0]["radius_m"]["max"] == pytest.approx(max(float(np.max(r)) for _, r in spheres))
