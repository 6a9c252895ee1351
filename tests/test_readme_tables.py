"""The marked tables of README.md and the docs pages are what the committed data files make: the paper
scenarios' table (README, docs/paper.md) from docs/results/paper_metrics.json, the speed tables (README's env
table, docs/performance.md) from docs/results/speed.json, the benchmark tables (README's short ones,
docs/benchmark.md) from docs/results/rl_benchmark.json, each by the function its ``--readme`` uses; and that
mechanism itself."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dualarm_env.records import provenance, read_block, write_blocks
from evaluate import paper
from evaluate.scenarios import _on_target

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
_spec = importlib.util.spec_from_file_location("speed_tables", ROOT / "benchmarks" / "speed_tables.py")
speed_tables = importlib.util.module_from_spec(_spec)  # a benchmark script's module, not a package's
_spec.loader.exec_module(speed_tables)


def _remade(tmp_path, write, page: str = "README.md") -> tuple[str, str]:
    """(the page as committed, the page after ``write(copy)`` rewrote its blocks in a copy)."""
    text = (ROOT / page).read_text()
    copy = tmp_path / page.replace("/", "_")
    copy.write_text(text)
    write(copy)
    return text, copy.read_text()


def _same(text, remade, begin, end, page="README.md"):
    assert read_block(text, begin, end) is not None, f"{page} has no {begin!r} line"
    committed, made = read_block(text, begin, end), read_block(remade, begin, end)
    diff = [f"{page}: {a!r}\nmade:   {b!r}" for a, b in zip(committed, made) if a != b]
    assert committed == made, f"{begin}: {page}'s table is not what the data makes\n" + "\n".join(diff[:3] or [
        f"{len(committed)} lines in {page}, {len(made)} made"])


def test_the_paper_table_is_made_from_paper_metrics_json(tmp_path):
    data = json.loads((RESULTS / "paper_metrics.json").read_text())
    robots = {m["robot"] for m in data["runs"].values()}
    assert {"modular", "baxter"} <= robots  # every run of the main job (robots registered by other tests aside)
    assert {spec.name for spec in paper.paper_runs() if spec.robot in robots} == set(data["runs"])
    for page in ("README.md", "docs/paper.md"):
        text, remade = _remade(tmp_path, lambda copy: write_blocks(copy, paper.readme_blocks(data)), page)
        _same(text, remade, *paper.README_TABLE, page=page)
        assert text == remade


def test_the_speed_tables_are_made_from_speed_json(tmp_path):
    data = json.loads((RESULTS / "speed.json").read_text())
    assert {"env", "planner", "shield"} <= set(data)
    for key in ("env", "planner", "shield"):
        machine = data[key]["machine"]
        assert machine["cpu"] and machine["cores"] >= 1 and machine["date"] and len(machine["commit"]) == 40
    for page, names in (("README.md", ["env"]), ("docs/performance.md", speed_tables.TABLES)):
        text, remade = _remade(tmp_path, lambda copy: write_blocks(copy, speed_tables.readme_blocks(data)), page)
        for name in names:
            _same(text, remade, *speed_tables.marker(name), page=page)
        assert text == remade


def test_the_benchmark_tables_are_made_from_rl_benchmark_json(tmp_path, capsys):
    """As the README says to remake them: ``python -m evaluate agents --from-json ... --readme`` (its tables
    and figures go to a temporary folder; ~40 s, most of it the figures)."""
    from evaluate.agents import README_TABLE
    from evaluate.agents import main as agents_main
    from evaluate.agents.tables import HEADLINE_TABLE, update_readme

    source = RESULTS / "rl_benchmark.json"
    out = tmp_path / "agents"
    text, remade = _remade(tmp_path, lambda copy: agents_main(["--from-json", str(source), "--out", str(out),
                                                               "--readme", str(copy)]))
    envs = sorted({r["env"] for r in json.loads(source.read_text())["rows"]})
    for env_id in envs:
        _same(text, remade, HEADLINE_TABLE[0].format(env=env_id), HEADLINE_TABLE[1])
    assert text == remade
    made = json.loads((out / "rl_benchmark.json").read_text())  # the same --readme writer, on the docs page
    page = "docs/benchmark.md"
    text, remade = _remade(tmp_path, lambda copy: update_readme(copy, made["rows"], made["comparisons"]), page)
    for env_id in envs:
        _same(text, remade, README_TABLE[0].format(env=env_id), README_TABLE[1], page=page)
    assert text == remade
    # every other file it writes is the committed one: docs/results' byte for byte, docs/figures' pixel for pixel
    for name in ("agents.md", "agents.csv", "rl_benchmark.json"):
        assert (out / name).read_bytes() == (RESULTS / name).read_bytes(), f"{name} is not what the data makes"
    figures = {f"{kind}_{env_id.split('/')[-1]}.png" for env_id in envs
               for kind in ("learning_curves", "return_vs_violations", "aggregates", "per_task")}
    assert {p.name for p in out.glob("*.png")} == figures
    from matplotlib.image import imread

    for name in sorted(figures):
        np.testing.assert_array_equal(imread(out / name), imread(ROOT / "docs" / "figures" / name), err_msg=name)


@pytest.mark.parametrize("grid, env", [("tracks_dynamic", "ModularDynamic-v1"), ("tracks_crossing", "BaxterCrossing-v1")])
def test_the_track_tables_and_figures_are_made_from_their_grid_files(tmp_path, grid, env):
    """docs/tracks.md's agents tables and the track's figures in docs/figures are what ``python -m evaluate
    agents --from-json GRID --readme docs/tracks.md`` makes from the track's data file."""
    from matplotlib.image import imread

    from evaluate.agents import README_TABLE
    from evaluate.agents import main as agents_main

    out = tmp_path / "track"
    text, remade = _remade(tmp_path, lambda copy: agents_main(["--from-json", str(RESULTS / "grids" / f"{grid}.json"),
                                                               "--out", str(out), "--readme", str(copy)]), "docs/tracks.md")
    assert text == remade
    assert read_block(text, *[m.format(env=f"dualarm/{env}") for m in README_TABLE]) is not None
    for kind in ("learning_curves", "return_vs_violations", "aggregates", "per_task"):
        name = f"{kind}_{env}.png"
        np.testing.assert_array_equal(imread(out / name), imread(ROOT / "docs" / "figures" / name), err_msg=name)


def test_marked_blocks_are_rewritten_between_their_markers_only(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("top\n<!-- a -->\nold\n<!-- /a -->\nmiddle\n<!-- b -->\n<!-- /a -->\nbottom\n")
    assert write_blocks(page, {("<!-- a -->", "<!-- /a -->"): ["new", "lines"],
                               ("<!-- c -->", "<!-- /c -->"): ["absent"]}) == ["<!-- a -->"]
    assert page.read_text() == "top\n<!-- a -->\nnew\nlines\n<!-- /a -->\nmiddle\n<!-- b -->\n<!-- /a -->\nbottom\n"
    assert read_block(page.read_text(), "<!-- b -->", "<!-- /a -->") == []
    assert read_block(page.read_text(), "<!-- c -->", "<!-- /c -->") is None
    before = page.read_text()
    with pytest.raises(ValueError, match="has no '<!-- /b -->' after it"):
        write_blocks(page, {("<!-- a -->", "<!-- /a -->"): ["x"], ("<!-- b -->", "<!-- /b -->"): ["y"]})
    assert page.read_text() == before  # nothing written


def test_on_target_times_and_errors():
    t = np.arange(1, 6) * 0.1
    error = np.array([[0.2, 0.001], [0.005, 0.001], [0.02, 0.002], [0.003, 0.5], [0.002, 0.6]])
    out = _on_target(t, error)
    assert out["initial_error_m"] == [0.2, 0.001]
    assert out["on_target_from_s"] == [0.4, None]  # arm 2 ends off target
    assert out["last_on_target_s"] == [0.5, 0.3]


def test_the_main_job_writes_its_json_and_the_readme_table(tmp_path, monkeypatch, capsys):
    from evaluate.__main__ import main

    monkeypatch.chdir(tmp_path)  # no runs/ here: the main job evaluates no agents
    readme = tmp_path / "README.md"
    readme.write_text(f"text\n{paper.README_TABLE[0]}\n| old |\n{paper.README_TABLE[1]}\nmore\n")
    assert main(["--duration", "0.02", "--no-figures", "--out", "out", "--json", "m.json", "--note", "a test",
                 "--readme", str(readme)]) == 0
    data = json.loads((tmp_path / "m.json").read_text())
    assert list(data["runs"]) == [spec.name for spec in paper.paper_runs()]
    assert data["machine"]["note"] == "a test" and data["machine"]["cores"] >= 1
    assert data["job"]["figures"] is False and data["job"]["wall_clock_s"] > 0
    assert data["runs"]["modular_tracking_rnn_noise50"]["noise_std_rad_s"] == pytest.approx(50**0.5)
    table = paper.paper_table(data["runs"])
    assert readme.read_text() == "text\n" + "\n".join([paper.README_TABLE[0], *table, paper.README_TABLE[1]]) + "\nmore\n"
    assert any("modular two circles, RNN, noise cov. 50 |" in line and r"\|\|e\|\|" in line for line in table)
    readme.write_text(f"{paper.README_TABLE[0]}\n{paper.README_TABLE[1]}\n")  # remade from the file alone
    assert main(["--from-json", "m.json", "--readme", str(readme)]) == 0
    assert readme.read_text().split("\n")[1:-2] == table


@pytest.mark.parametrize("argv, match", [
    (["--readme", "R.md"], "add --json"),
    (["--robot", "modular", "--scenario", "tracking", "--planner", "qp", "--json"], "not a single run"),
    (["--note", "x"], "add --json"),
    (["--json", "m.json", "--readme", "plain.md"], "has no '<!-- paper table -->' line"),
    (["--json", "m.json", "--readme", "open.md"], "has no '<!-- /paper table -->' after it"),
    (["--from-json", "missing.json"], "is not a file"),
])
def test_evaluate_refuses_bad_json_and_readme_requests_before_any_run(argv, match, tmp_path, monkeypatch, capsys):
    from evaluate.__main__ import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "R.md").write_text(f"{paper.README_TABLE[0]}\n{paper.README_TABLE[1]}\n")
    (tmp_path / "plain.md").write_text("no markers\n")
    (tmp_path / "open.md").write_text(f"{paper.README_TABLE[0]}\n| open |\n")
    with pytest.raises(SystemExit) as exit_info:
        main(argv + ["--out", "out"])
    assert exit_info.value.code == 2 and match in capsys.readouterr().err
    assert not (tmp_path / "out" / "summary.md").exists() and not (tmp_path / "m.json").exists()


def test_the_speed_tables_read_each_rows_fields_not_its_name():
    """speed.json's rows name themselves by fields (env, mode, shield, ...): the committed file, whose older
    rows hold some fields only in their space-joined names, makes the same tables as the same rows with
    every field stored and names that say nothing."""
    data = json.loads((RESULTS / "speed.json").read_text())
    fielded = {key: dict(entry) for key, entry in data.items()}
    for key, section in speed_tables.FIELDS:
        if key in data:
            rows = speed_tables.rows_of(data[key], key, section)
            assert all(set(speed_tables.FIELDS[key, section]) <= set(row) for row in rows)
            fielded[key][section] = {f"row {i}": row for i, row in enumerate(rows)}
    assert speed_tables.readme_blocks(fielded) == speed_tables.readme_blocks(data)
    assert len(speed_tables.readme_blocks(data)) == len(speed_tables.TABLES)


def test_a_benchmark_writes_its_key_of_speed_json_and_the_readme_tables(tmp_path):
    """The env benchmark (as a script) adds its key to the file, keeping the others, with the machine."""
    target = tmp_path / "speed.json"
    kept = {"machine": provenance(), "settings": {"duration_s": 1.0, "imports": []}, "ticks": [], "bare_daqp": {}}
    target.write_text(json.dumps({"planner": kept}))
    begin, end = speed_tables.marker("env")
    readme = tmp_path / "README.md"
    readme.write_text(f"{begin}\n{end}\n")
    out = subprocess.run([sys.executable, "benchmarks/env_speed.py", "--envs", "dualarm/Modular-v0", "--steps", "5",
                          "--resets", "1", "--loads", "1", "--physics", "pybullet", "--json", str(target), "--note", "beside the tests",
                          "--readme", str(readme)], cwd=ROOT, capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    data = json.loads(target.read_text())
    assert data["planner"] == kept
    env = data["env"]
    assert set(env["ours"]) == {"dualarm/Modular-v0 kinematic", "dualarm/Modular-v0 dynamic"}
    assert env["settings"]["steps"] == 5 and env["machine"]["note"] == "beside the tests"
    assert "load_average_end" in env["machine"]
    assert readme.read_text().split("\n")[1:-2] == speed_tables.env_table(env)
    bad = subprocess.run([sys.executable, "benchmarks/shield_speed.py", "--readme", str(readme)], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, check=False)
    assert bad.returncode == 2 and "add --json" in bad.stderr


def _crossing_rows(text: str) -> dict[str, list[str]]:
    """docs/tracks.md's crossing table: planner label -> its cells."""
    start = text.index("| planner | return [95% CI over tasks] | stalled")
    lines = text[start:].split("\n\n")[0].split("\n")[2:]
    return {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip("|").split("|")] for line in lines)}


def test_the_crossing_table_is_what_crossing_planners_json_holds():
    """Each planner's return interval, stalled count, median time to the stall and violation count in
    docs/tracks.md are the committed per-task lists' (every number of the table checked)."""
    data = json.loads((RESULTS / "tracks" / "crossing_planners.json").read_text())
    rows = _crossing_rows((ROOT / "docs" / "tracks.md").read_text())
    labels = {"RNN": "planner rnn", "QP (daqp)": "planner qp", "JMPI": "planner jmpi"}
    assert set(rows) == set(labels)
    for label, group in labels.items():
        row = next(r for r in data["rows"] if r["group"] == group)
        per_task = next(p for p in data["planners"] if p["group"] == group)
        stalled, times = np.array(per_task["eval_stalled"]), np.array(per_task["eval_stall_times"])
        ended = np.array(per_task["eval_collisions"]) + np.array(per_task["eval_joint_limit_violations"])
        n = len(stalled)
        ret, count, median, violations = rows[label]
        assert ret == f"{row['return']:.1f} [{row['return_lo']:.1f}, {row['return_hi']:.1f}]"
        assert count == f"{int(stalled.sum())} of {n}"
        assert median == (f"{np.median(times[stalled > 0]):.1f} s" if stalled.any() else "-")
        assert violations.split(" ")[0] == str(int(ended.sum()))


def test_every_plan_table_is_made_from_its_plan_file(tmp_path):
    """Each ``<!-- plan table PATH -->`` block of README.md and the docs pages is ``plan_table`` of PATH, as
    ``python -m train sweep FILE --plan --plan-json PATH --readme PAGE`` writes it."""
    import re

    from train.compute_plan import PLAN_TABLE, plan_table

    found = 0
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = page.read_text()
        for path in re.findall(r"^<!-- plan table (\S+) -->$", text, flags=re.MULTILINE):
            block = read_block(text, PLAN_TABLE[0].format(path=path), PLAN_TABLE[1])
            assert block == plan_table(json.loads((ROOT / path).read_text())), f"{page.name}: {path}"
            found += 1
    assert found >= 1
    plan = json.loads((RESULTS / "plans" / "modular_v1.json").read_text())
    assert plan_table(plan)[-1].endswith(f"| {plan['total_hours']:.1f} |") and len(plan_table(plan)) == len(plan["rows"]) + 3


def test_the_whole_body_speed_table_is_what_its_file_holds():
    """docs/performance.md's v0 / v1 Baxter table and the training ratio: the steps per second that
    docs/results/whole_body_speed.json (and speed.json's v0 training) hold, rounded as printed."""
    data = json.loads((RESULTS / "whole_body_speed.json").read_text())
    rows = data["vector"]["rows"].values()

    def rate(env_id, shield, sub_envs):
        (row,) = [r for r in rows if r["env"] == env_id and r["shield"] == shield and str(r["sub_envs"]) == sub_envs]
        return f"{row['steps_per_s']:,.0f}"

    text = (ROOT / "docs" / "performance.md").read_text()
    for label, env_id in (("v0 (arm against arm)", "dualarm/Baxter-v0"), ("v1 (whole body)", "dualarm/Baxter-v1")):
        cells = [rate(env_id, "rnn", "single"), rate(env_id, "rnn", "8"), rate(env_id, "rnn", "64"),
                 rate(env_id, "none", "64")]
        assert f"| {label} | {' | '.join(cells)} |" in text, label
    v1 = data["train"]["rows"]["ppo batched, many envs"]["steps_per_s"]
    v0 = json.loads((RESULTS / "speed.json").read_text())["train"]["rows"]["ppo batched, many envs"]["steps_per_s"]
    assert f"trains at {v1:,.0f} steps/s on `dualarm/Baxter-v1`" in text and f"against {v0:,.0f} on" in text
    assert f"{v1 / v0:.2f}x" in text


def _track_settings():
    spec = importlib.util.spec_from_file_location("track_settings", ROOT / "scripts" / "track_settings.py")
    module = importlib.util.module_from_spec(spec)  # a script's module, not a package's
    spec.loader.exec_module(module)
    return module


def test_the_dynamic_settings_table_and_the_readme_losses_are_made_from_their_file(tmp_path):
    """docs/tracks.md's settings table is what ``scripts/track_settings.py --from-json`` makes from the
    committed dynamic_settings.json, and the README's planner losses at the tracks' setting are its bold
    rows' paired differences (sign turned)."""
    track_settings = _track_settings()
    source = RESULTS / "tracks" / "dynamic_settings.json"
    text, remade = _remade(tmp_path, lambda copy: track_settings.main(["--from-json", str(source), "--readme", str(copy)]),
                           "docs/tracks.md")
    _same(text, remade, *track_settings.TABLE, page="docs/tracks.md")
    readme = (ROOT / "README.md").read_text().replace("\n", " ")
    for robot, words in (("Modular", "of its return on the modular robot"), ("Baxter", "on Baxter")):
        row = next(line for line in read_block(text, *track_settings.TABLE) if line.startswith(f"| **{robot}**"))
        mean, interval = row.split("| **")[-1].split("**")[0].split(" ", 1)
        lo, hi = (float(v) for v in interval.strip("[]").split(", "))
        loss = f"{-float(mean):.1f} [{-hi:.1f}, {-lo:.1f}]"
        assert f"{loss} {words}" in readme, f"README should state {robot}'s loss as {loss}"


def test_track_settings_refuses_a_bad_page_before_any_episode_and_tables_a_run_without_nominal(tmp_path, capsys):
    """A --readme page without the table's markers is refused before any rollout (a run takes 20 min); a
    results file without a robot's nominal row gives its rows no difference ("-") rather than a KeyError."""
    track_settings = _track_settings()
    page = tmp_path / "page.md"
    page.write_text(f"# x\n{track_settings.TABLE[0]}\n")  # no end marker
    for readme in (page, tmp_path / "absent.md"):
        with pytest.raises(SystemExit):
            track_settings.main(["--episodes", "1", "--robots", "Modular", "--readme", str(readme)])
        assert "must be a file with a <!-- settings table --> line" in capsys.readouterr().err
    data = json.loads((RESULTS / "tracks" / "dynamic_settings.json").read_text())
    delayed = [r for r in data["rows"] if r["setting"] == "delay 4"]
    lines = track_settings.settings_table({"rows": delayed})
    assert len(lines) == 2 + 4 and [line.split(" | ")[4] for line in lines[2:]] == ["-"] * 4  # 2 robots x 2 shields


def test_the_readme_crossing_numbers_are_the_track_tables():
    """The README's crossing sentence quotes docs/tracks.md's crossing table (made from its grid file and
    checked above): the residual's paired difference, the shielded groups' success and return."""
    from evaluate.agents import README_TABLE

    block = read_block((ROOT / "docs" / "tracks.md").read_text(),
                       README_TABLE[0].format(env="dualarm/BaxterCrossing-v1"), README_TABLE[1])
    table = block[:block.index("")]  # the groups' table; the comparisons' follows
    rows = {line.split(" | ")[0][2:]: line.split(" | ") for line in table[2:]}
    shielded, bc = rows["ppo / shield rnn / ends at error > 0.3 m"], rows["ppo+bc / shield rnn / ends at error > 0.3 m"]
    residual = rows["ppo / shield rnn / residual x0.0204031 / ends at error > 0.6 m"]
    planner = rows["planner rnn"]
    readme = (ROOT / "README.md").read_text().replace("\n", " ")
    assert f"residual PPO is closest, paired {residual[6]}" in readme
    assert f"success {shielded[9]} and {bc[9]} of the episodes against the planner's {planner[9].split(' ')[0]}" in readme
    assert f"returns of {shielded[3].split(' ')[0]} and {bc[3].split(' ')[0]}," in readme
