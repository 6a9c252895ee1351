"""The crossing task family (dualarm_env/crossing.py): the hands on target at the start, the circle's
diameter apart all along, swapping sides within 6.3 s, inside the reach; refused for a planar robot."""

import gymnasium as gym
import numpy as np
import pytest

import dualarm_env
from dualarm_env.crossing import MIN_CLEARANCE, REACH_MARGIN
from dualarm_env.tasks import make_task


def test_crossing_tasks_make_the_hands_swap_sides_apart_and_in_reach():
    robot = dualarm_env.get_robot("baxter")
    env = gym.make("dualarm/Baxter-v1", task="crossing")
    u = env.unwrapped
    (s1, r1), (s2, r2) = (arm.reach() for arm in robot.kinematics.arms)
    lateral = (s2 - s1) / np.linalg.norm(s2 - s1)
    t = np.linspace(0.0, 6.3, 400)
    for seed in range(12):
        _, info = env.reset(seed=seed)
        assert max(info["tracking_error"]) < 1e-9  # the hands start on their targets
        assert info["min_distance"] >= robot.safety_distance  # a collision-free start
        x = np.array([u.reference(ti)[0] for ti in t])  # (T, 2, 3)
        apart = np.linalg.norm(x[:, 1] - x[:, 0], axis=1)
        assert apart.min() >= robot.safety_distance + MIN_CLEARANCE - 1e-9
        np.testing.assert_allclose(apart, apart[0], rtol=1e-9)  # diametrically opposite on one circle
        side = (x[:, 1] - x[:, 0]) @ lateral
        assert side[0] > 0 and side.min() < 0  # arm 2's hand ends up on arm 1's side: they swap
        for i, (shoulder, reach) in enumerate(((s1, r1), (s2, r2))):
            assert np.linalg.norm(x[:, i] - shoulder, axis=1).max() <= reach - REACH_MARGIN + 1e-9
    env.close()


def test_the_crossing_family_is_seeded_and_split():
    env = gym.make("dualarm/Baxter-v1", task="crossing")
    first = env.reset(seed=3)[0]
    np.testing.assert_array_equal(env.reset(seed=3)[0], first)
    other = gym.make("dualarm/Baxter-v1", task="crossing", task_split="eval")
    assert not np.array_equal(other.reset(seed=3)[0], first)
    env.close()
    other.close()


def test_a_planar_robot_has_no_crossing_task():
    with pytest.raises(ValueError, match="crossing"):
        make_task("crossing", dualarm_env.get_robot("modular"))


def _outcomes_script():
    """scripts/crossing_outcomes.py as a module (a script's, not a package's)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "crossing_outcomes.py"
    spec = importlib.util.spec_from_file_location("crossing_outcomes", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_crossing_outcomes_sort_every_episode_into_one_outcome():
    """scripts/crossing_outcomes.py: each episode in exactly one outcome (a violation first, whatever came
    before it), on hand-made records; on the committed grid the planners' counts are those docs/tracks.md
    states (RNN: 17 of 20 stalled, 2 ended by a violation)."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    module = _outcomes_script()
    record = {"eval_stalled": [0, 1, 1, 0, 1, 0], "eval_success": [1, 1, 0, 0, 1, 1],
              "eval_collisions": [0, 0, 0, 0, 1, 0], "eval_joint_limit_violations": [0, 0, 0, 0, 0, 1]}
    assert module.outcomes(record).tolist() == [0, 1, 2, 3, 4, 4]
    data = json.loads((root / "docs" / "results" / "grids" / "tracks_crossing.json").read_text())
    rows = {line.split(" | ")[0][2:]: line.split(" | ")[1:] for line in module.outcome_table(data, "dualarm/BaxterCrossing-v1")[2:]}
    runs, episodes, *counts = rows["planner rnn"][:2 + len(module.OUTCOMES)]
    assert (runs, episodes) == ("1", "20") and sum(map(int, counts)) == 20
    through, recovered, stuck, off, violated = map(int, counts)
    planner = next(p for p in data["planners"] if p["group"] == "planner rnn")
    stalled = np.array(planner["eval_stalled"], dtype=bool)
    ended = np.add(planner["eval_collisions"], planner["eval_joint_limit_violations"]) > 0
    assert stalled.sum() == 17 and violated == ended.sum() == 2  # as docs/tracks.md's crossing table says
    assert recovered + stuck == (stalled & ~ended).sum() and recovered == sum(planner["eval_success"]) - through
    assert through + off == (~stalled & ~ended).sum()
    with pytest.raises(ValueError, match="has no records"):
        module.outcome_table(data, "dualarm/Baxter-v1")


def test_crossing_outcomes_write_the_page_table_between_its_markers(tmp_path):
    """``--readme PAGE`` writes the table between the page's markers and leaves the rest; a page without them
    is refused before anything is written. docs/tracks.md's table is what the committed grid file makes."""
    import json
    from pathlib import Path

    from dualarm_env.records import read_block

    root = Path(__file__).resolve().parents[1]
    module = _outcomes_script()
    grid = root / "docs" / "results" / "grids" / "tracks_crossing.json"
    made = module.outcome_table(json.loads(grid.read_text()), "dualarm/BaxterCrossing-v1")
    page = tmp_path / "page.md"
    page.write_text(f"top\n{module.TABLE[0]}\nold\n{module.TABLE[1]}\nbottom\n")
    module.main([str(grid), "--readme", str(page)])
    assert page.read_text() == "\n".join(["top", module.TABLE[0], *made, module.TABLE[1], "bottom", ""])
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    with pytest.raises(SystemExit):
        module.main([str(grid), "--readme", str(bare)])
    assert bare.read_text() == "no markers\n"
    assert read_block((root / "docs" / "tracks.md").read_text(), *module.TABLE) == made


def test_the_committed_crossing_strip_is_the_grid_runs_episode_on_its_task():
    """docs/results/tracks/crossing_strip.json (docs/tracks.md's strip) shows the episodes the grid file
    scores: each row's return and stall are the grid's for that run (or planner) on the strip's task."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "docs" / "results"
    strip = json.loads((root / "tracks" / "crossing_strip.json").read_text())
    grid = json.loads((root / "grids" / "tracks_crossing.json").read_text())
    task = grid["evaluation_seeds"].index(strip["seed"])
    assert strip["task_split"] == grid["task_split"] == "eval" and strip["env"] == "dualarm/BaxterCrossing-v1"
    agent = next(r for r in grid["runs"] if Path(r["run"]).name == Path(strip["run"]).name)
    planner = next(p for p in grid["planners"] if p["group"] == f"planner {strip['planner']}")
    assert [row["label"] for row in strip["rows"]] == [agent["group"], planner["group"]]
    for row, record in zip(strip["rows"], (agent, planner)):
        assert row["return"] == pytest.approx(record["eval_returns"][task], abs=1e-6)
        assert row["stalled"] == record["eval_stalled"][task] and row["success"] == record["eval_success"][task]
    assert strip["rows"][0]["return"] > strip["rows"][1]["return"]  # the page's reading: the agent gets through
