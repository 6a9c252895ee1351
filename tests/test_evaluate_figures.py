"""evaluate/agents/figures.py and evaluate/figures.py: the scores the aggregate figure plots, every figure
laid out for 1 to 16 groups (no two texts overlap, none leaves the canvas), the planners on the return
plots."""

from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from unittest.mock import patch

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text

from evaluate import figures as paper_figures
from evaluate.agents import figures

ENV = "dualarm/Modular-v1"
PLANNERS = ("planner rnn", "planner qp", "planner jmpi")
DPI = 40  # low: the layout is in inches and points, the same at any dpi


def test_normalised_scores_divide_by_the_rnn_planners_return():
    """Agents as (runs, tasks), planners as (1, tasks), all divided by the RNN planner's row return."""
    from evaluate.agents.figures import normalised_scores

    env = "dualarm/Modular-v0"
    data = {"rows": [{"env": env, "group": "planner rnn", "return": 200.0}],
            "runs": [{"env": env, "group": "ppo / shield rnn", "eval_returns": [100.0, 300.0, 200.0]},
                     {"env": env, "group": "ppo / shield rnn", "eval_returns": [50.0, 150.0, 250.0, 400.0]},
                     {"env": "dualarm/Baxter-v0", "group": "ppo / shield rnn", "eval_returns": [1.0]}],
            "planners": [{"env": env, "group": "planner rnn", "eval_returns": [180.0, 220.0]}]}
    scores = normalised_scores(data, env)
    np.testing.assert_allclose(scores["ppo / shield rnn"], [[0.5, 1.5, 1.0], [0.25, 0.75, 1.25]])  # common tasks
    np.testing.assert_allclose(scores["planner rnn"], [[0.9, 1.1]])


@contextmanager
def saved_figures():
    """Every figure saved inside: (file name, figure, the window extents of the texts drawn on it), drawn at
    DPI instead of written."""
    saved, drawn = [], []
    draw = Text.draw

    def recording_draw(text, renderer):
        draw(text, renderer)
        if text.get_visible() and text.get_text().strip():
            drawn.append((text.get_text(), text.get_window_extent(renderer)))

    def drawing_savefig(fig, path, **kwargs):
        drawn.clear()
        fig.set_dpi(DPI)
        fig.draw_without_rendering()  # every artist laid out and drawn, no pixel written
        saved.append((Path(path).name, fig, list(drawn)))

    with patch.object(Text, "draw", recording_draw), patch.object(Figure, "savefig", drawing_savefig):
        yield saved


def layout_problems(fig, texts) -> list[str]:
    """Texts drawn off the canvas, and pairs of texts whose extents overlap (by more than half a pixel)."""
    box = fig.bbox
    problems = [f"off the canvas: {s!r}" for s, b in texts
                if b.x0 < box.x0 - 0.5 or b.y0 < box.y0 - 0.5 or b.x1 > box.x1 + 0.5 or b.y1 > box.y1 + 0.5]
    extents = np.array([b.extents for _, b in texts]).reshape(-1, 4)
    x0, y0, x1, y1 = (extents[:, i] for i in range(4))
    wide = np.minimum(x1[:, None], x1[None]) - np.maximum(x0[:, None], x0[None])
    high = np.minimum(y1[:, None], y1[None]) - np.maximum(y0[:, None], y0[None])
    for i, j in zip(*np.nonzero(np.triu((wide > 0.5) & (high > 0.5), 1))):
        problems.append(f"overlap: {texts[i][0]!r} and {texts[j][0]!r}")
    return problems


def group_names(n: int) -> list[str]:
    """``n`` method groups, named as the benchmark names them (the longest ones too)."""
    kinds = ("ppo / shield none / lagrangian / ends at error > 0.3 m", "sac / shield rnn",
             "ppo / shield rnn / residual x0.1", "ppo+bc / shield rnn", "ppo / shield none / penalty",
             "bc / shield none")
    return [f"{kinds[i % len(kinds)]}{'' if i < len(kinds) else f' / variant {i}'}" for i in range(n)]


def benchmark_data(n: int, tasks: int = 6, seeds: int = 3) -> dict:
    """rl_benchmark.json's content for one env with ``n`` agent groups of ``seeds`` runs, and the planners."""
    rng = np.random.default_rng(n)
    steps = np.linspace(0, 200_000, 21)
    runs = [{"env": ENV, "group": group, "seed": seed, "eval_returns": list(rng.uniform(0, 250, tasks)),
             "train_violations": float(rng.choice([0, 3, 1e4])), "eval_return": float(rng.uniform(0, 250)),
             "return_curve": {"timesteps": list(steps[1:]), "return": list(rng.uniform(0, 250, 20))},
             "violation_curve": {"timesteps": list(steps), "total": list(np.cumsum(rng.integers(0, 50, 21)))}}
            for group in group_names(n) for seed in range(seeds)]
    planners = [{"env": ENV, "group": p, "eval_returns": list(rng.uniform(150, 250, tasks)),
                 "eval_success": list(rng.integers(0, 2, tasks).astype(float))} for p in PLANNERS]
    rows = [{"env": ENV, "kind": "planner", "group": p["group"], "return": float(np.mean(p["eval_returns"])),
             "return_mean": float(np.mean(p["eval_returns"]))} for p in planners]
    return {"evaluation_seeds": list(range(100_000, 100_000 + tasks)), "task_split": "eval", "rows": rows,
            "runs": runs, "planners": planners,
            "tasks": [{"env": ENV, "task": "random_within_reach",
                       "reach_excess": list(rng.uniform(-0.1, 0.1, tasks))}]}


def quick_intervals(scores, function, **kwargs):
    """``statistics.seeded_intervals`` without its bootstrap (the layout does not depend on the interval)."""
    point = {group: function(x) for group, x in scores.items()}
    return point, {group: np.array([p - 0.05, p + 0.05]) for group, p in point.items()}


@pytest.mark.parametrize("n", [1, 3, 16])
def test_the_benchmark_figures_are_laid_out_for_any_number_of_groups(n, tmp_path, monkeypatch):
    """Each figure of ``evaluate agents`` with ``n`` groups: no two texts overlap and none leaves the canvas;
    the return plots draw a line per planner, named in the legend; the titles name the task and the split."""
    monkeypatch.setattr(figures, "seeded_intervals", quick_intervals)
    data = benchmark_data(n)
    with saved_figures() as saved:
        figures.learning_curves(data["runs"], tmp_path, data["rows"])
        figures.return_vs_violations(data["runs"], data["rows"], tmp_path, data)
        figures.aggregates(data, tmp_path)
        figures.per_task_figure(data, tmp_path)
    kinds = ("learning_curves", "return_vs_violations", "aggregates", "per_task")
    assert [name for name, _, _ in saved] == [f"{kind}_Modular-v1.png" for kind in kinds]
    for name, fig, texts in saved:
        assert layout_problems(fig, texts) == [], name
        if name.startswith(("learning_curves", "return_vs_violations")):
            ax = fig.axes[0]
            levels = {line.get_label().split(":")[0]: line.get_ydata()[0] for line in ax.get_lines()}
            assert {p: levels.get(p) for p in PLANNERS} == {r["group"]: r["return"] for r in data["rows"]}
            legends = [lg for lg in [*fig.legends, ax.get_legend()] if lg]
            assert set(PLANNERS) <= {t.get_text().split(":")[0] for lg in legends for t in lg.get_texts()}
        if not name.startswith("learning_curves"):  # that one's returns are training-time evaluations
            title = fig.get_suptitle() + fig.axes[0].get_title()
            assert "task random_within_reach, split eval, 6 tasks" in title.replace("\n", " "), name
        if name.startswith("aggregates"):  # the planners (one run each, drawn grey) are not agent groups
            assert "(3 per agent group)" in fig.get_suptitle().replace("\n", " ")
            grey = [b for b in fig.axes[0].patches if b.get_facecolor()[:3] == pytest.approx((0.4, 0.4, 0.4))]
            assert len(grey) == len(PLANNERS)


def test_the_figures_refuse_what_they_cannot_draw(tmp_path):
    """A ValueError naming the argument: a data file without its lists, no run to compare, no frame."""
    for draw in (figures.aggregates, figures.per_task_figure):
        with pytest.raises(ValueError, match=r"data must be rl_benchmark.json's content, .* \['runs'\]"):
            draw({"rows": []}, tmp_path)
    with pytest.raises(ValueError, match="results"):
        paper_figures.comparison_figure([], tmp_path / "compared.png", "none")
    with pytest.raises(ValueError, match="snapshots"):
        paper_figures.snapshot_figure({}, tmp_path / "snapshots.png")


def run_result(robot: str, ticks: int = 40) -> SimpleNamespace:
    """A run's traces and metrics as ``evaluate.scenarios.run_scenario`` returns them, made up."""
    from dualarm_env import get_robot

    spec = get_robot(robot)
    n, rng = sum(spec.kinematics.dofs), np.random.default_rng(0)
    t = np.linspace(0, 10, ticks)
    q = (spec.limits[0] + spec.limits[1]) / 2 + 0.05 * np.sin(t[:, None] + np.arange(n))  # arms spread flat
    traces = {"t": t, "error": rng.uniform(1e-5, 1e-1, (ticks, 2)),
              "min_distance": rng.uniform(0.1, 0.4, ticks),
              "solution_error": rng.uniform(1e-4, 1, ticks), "residual": rng.uniform(1e-4, 1, ticks),
              "lambda1": rng.normal(size=(ticks, 3)), "lambda2": rng.normal(size=(ticks, 6)),
              "qdot": rng.normal(size=(ticks, n)), "q": q}
    metrics = {"robot": robot, "scenario": "circles", "planner": "rnn", "noise_std_rad_s": 0.0}
    return SimpleNamespace(traces=traces, metrics=metrics)


@pytest.mark.parametrize("n", [1, 3, 16])
def test_the_paper_figures_are_laid_out_for_any_number_of_groups(n, tmp_path):
    """``python -m evaluate``'s figures (a run's panels, planners compared, joint ranges, PyBullet snapshots)
    with ``n`` runs or frames: no two texts overlap and none leaves the canvas."""
    results = [run_result("baxter") for _ in range(n)]
    for i, r in enumerate(results):
        r.metrics = {**r.metrics, "planner": ("rnn", "qp", "jmpi")[i % 3], "noise_std_rad_s": 0.01 * (i // 3)}
    with saved_figures() as saved:
        paper_figures.comparison_figure(results, tmp_path / "compared.png", "baxter planners")
        frames = {5.0 * i: np.zeros((24, 32, 3)) for i in range(n)}
        paper_figures.snapshot_figure(frames, tmp_path / "snapshots.png", "baxter_circles_rnn")
        if n == 1:  # panels that do not depend on the number of runs; the joint ranges: Baxter's runs only
            for robot in ("modular", "baxter"):
                paper_figures.run_figure(run_result(robot), tmp_path / f"{robot}.png")
            paper_figures.joint_range_figure(run_result("baxter"), tmp_path / "baxter_ranges.png")
    for name, fig, texts in saved:
        assert layout_problems(fig, texts) == [], name
