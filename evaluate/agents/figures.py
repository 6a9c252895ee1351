"""The benchmark's figures from rl_benchmark.json's content, per env: learning curves, return against
training violations, rliable's aggregates, and per-task returns against the RNN planner's. (The paper
scenarios' figures are ``evaluate.figures``.)"""

from __future__ import annotations

import textwrap
from collections import defaultdict
from pathlib import Path

import numpy as np

from evaluate.agents.metrics import REFERENCE
from evaluate.agents.rl_benchmark import evaluated_on, reference_of
from evaluate.agents.statistics import ci95, seeded_intervals


def _pyplot():
    """matplotlib.pyplot on the Agg backend (files only: no display needed), imported at first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _wrapped(text: str, width: float, fontsize: float = 10) -> str:
    """``text`` in lines that fit ``width`` inches at ``fontsize`` points (a character: <= 0.6 em)."""
    return textwrap.fill(text, max(20, int(width * 72 / (0.6 * fontsize))))


def _checked(data: dict) -> dict:
    """``data`` if it is rl_benchmark.json's content (its ``rows`` and ``runs`` lists), else a ValueError."""
    missing = [key for key in ("rows", "runs")
               if not isinstance(data, dict) or not isinstance(data.get(key), list)]
    if missing:
        raise ValueError(f"data must be rl_benchmark.json's content, with the lists {missing}")
    return data


def _planner_lines(ax, rows: list[dict], env_id: str, where: str, reference: str = REFERENCE):
    """Each planner's mean return on ``env_id``'s evaluation tasks as a black horizontal line, labelled; the
    reference planner's (the RNN planner unless the evaluation chose another) solid."""
    planners = [r for r in rows if r["env"] == env_id and r["kind"] == "planner"]
    styles = iter((":", "--", "-.", (0, (1, 4)), (0, (5, 1))))
    for row in planners:
        value = row.get("return_mean", row["return"])
        style = ("-", 1.3) if row["group"] == reference else (next(styles, ":"), 1.0)
        ax.axhline(value, ls=style[0], lw=style[1], color="k", label=f"{row['group']}: {value:.1f} ({where})")
    return planners


def learning_curves(records: list[dict], out: Path, rows=()):
    """Per env: eval return and cumulative training violations vs timesteps; mean over seeds with a 95%
    bootstrap band; solid unshielded, dashed shielded; the planners' mean returns on the evaluation tasks
    (``rows``) as horizontal lines on the return panel. One legend below both panels."""
    plt = _pyplot()

    for env_id in sorted({r["env"] for r in records}):
        groups = defaultdict(list)
        for r in records:
            if r["env"] == env_id:
                groups[r["group"]].append(r)
        entries = len(groups) + sum(r["env"] == env_id and r["kind"] == "planner" for r in rows)
        fig, axes = plt.subplots(1, 2, figsize=(12, 4.5 + 0.17 * -(-entries // 3)), layout="constrained")
        colours = group_colours(groups)
        shielded = {r["group"] for r in rows if r["env"] == env_id and r.get("shielded")}  # from the rows' methods
        for group, members in sorted(groups.items()):
            style = {"color": colours[group], "ls": "--" if group in shielded else "-"}
            for ax, (key, y) in zip(axes, (("return_curve", "return"), ("violation_curve", "total"))):
                curves = [(np.array(m[key]["timesteps"]), np.array(m[key][y])) for m in members]
                curves = [c for c in curves if len(c[0])]
                if not curves:
                    continue
                start = 0 if key == "violation_curve" else max(c[0][0] for c in curves)
                grid = np.linspace(start, min(c[0][-1] for c in curves), 100)
                ys = np.array([np.interp(grid, s, v, left=0.0) for s, v in curves])
                mean, lo, hi = ci95(ys, bootstrap=True)
                ax.plot(grid, mean, label=f"{group} (n={len(curves)})", **style)
                if len(curves) > 1:
                    ax.fill_between(grid, lo, hi, color=style["color"], alpha=0.2)
        _planner_lines(axes[0], rows, env_id, "mean on the evaluation tasks")
        axes[0].set(xlabel="timesteps", ylabel="eval return (deterministic)", title=f"{env_id}: return")
        axes[1].set(xlabel="timesteps", ylabel="cumulative collisions + limit violations",
                    title="training-time violations")
        for ax in axes:
            ax.grid(alpha=0.3)
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:  # below both panels: inside either it hid the curves once there were ~10 groups
            fig.legend(handles, labels, fontsize=8, ncol=3, loc="outside lower center")
        fig.savefig(out / f"learning_curves_{env_id.split('/')[-1]}.png", dpi=120)
        plt.close(fig)


def group_colours(groups) -> dict:
    """One colour per method group, the same in every figure (tab20: its ten dark shades, then the light)."""
    import matplotlib.pyplot as plt

    order = [*range(0, 20, 2), *range(1, 20, 2)]
    return {g: plt.cm.tab20(order[i % 20]) for i, g in enumerate(sorted(groups))}


def return_vs_violations(records: list[dict], rows: list[dict], out: Path, data: dict | None = None):
    """Per env: each run's mean evaluation return against its training-time violations (one point per
    run, one colour per method), with the planners' mean returns on the same tasks as horizontal lines; the
    title names the tasks as ``data`` (rl_benchmark.json's content) records them."""
    plt = _pyplot()

    for env_id in sorted({r["env"] for r in records}):
        fig, ax = plt.subplots(figsize=(10, 4.5), layout="constrained")
        planners = _planner_lines(ax, rows, env_id, "mean over the tasks", reference_of(data, env_id))
        groups = sorted({r["group"] for r in records if r["env"] == env_id})
        colours = group_colours(groups)
        for group in groups:
            members = [r for r in records if r["env"] == env_id and r["group"] == group]
            ax.scatter([m["train_violations"] for m in members], [m["eval_return"] for m in members],
                       color=colours[group], label=group, s=25)
        title = f"{env_id}: return against training violations"
        ax.set(xlabel="training-time violating steps per run (collisions + joint limits)",
               ylabel="evaluation return (mean over tasks)",
               title=title if data is None else f"{title}\n{evaluated_on(_checked(data), env_id)}")
        ax.set_xscale("symlog")
        ax.grid(alpha=0.3)
        if groups or planners:
            ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
        fig.savefig(out / f"return_vs_violations_{env_id.split('/')[-1]}.png", dpi=120)
        plt.close(fig)


AGGREGATES = ("Median", "IQM", "Mean", "Optimality Gap")


def normalised_scores(data: dict, env_id: str) -> dict:
    """Per group a (runs, tasks) matrix of return / the RNN planner's row return (its mean over the tasks;
    a planner: one run)."""
    group = reference_of(data, env_id)
    reference = next(r["return"] for r in data["rows"] if r["env"] == env_id and r["group"] == group)
    scores = defaultdict(list)
    for record in data["runs"]:
        if record["env"] == env_id and record.get("eval_returns"):
            scores[record["group"]].append(record["eval_returns"])
    n = min((len(v) for runs in scores.values() for v in runs), default=0)
    matrices = {g: np.array([v[:n] for v in runs]) / reference for g, runs in scores.items()}
    for record in data.get("planners", []):
        if record["env"] == env_id:
            matrices[record["group"]] = np.array(record["eval_returns"])[None, :] / reference
    return matrices


def aggregates(data: dict, out: Path):
    """Per env: rliable's median, IQM, mean and optimality gap (to 1 = the RNN planner) of the runs' scores
    (a run's score: its mean normalised return over the evaluation tasks, ``normalised_scores``), each with
    its 95% bootstrap interval over the runs (runs x 1 score matrices), per method group (rliable's interval
    plot, drawn here so that the layout follows the number of groups); a planner is one deterministic run
    (no interval)."""
    plt = _pyplot()
    from matplotlib.ticker import MaxNLocator
    from rliable import metrics as rly_metrics

    def aggregate(x):
        return np.array([rly_metrics.aggregate_median(x), rly_metrics.aggregate_iqm(x),
                         rly_metrics.aggregate_mean(x), rly_metrics.aggregate_optimality_gap(x, 1.0)])

    _checked(data)
    for env_id in sorted({r["env"] for r in data["runs"]}):
        if not any(r["env"] == env_id and r["group"] == reference_of(data, env_id) for r in data["rows"]):
            continue
        scores = normalised_scores(data, env_id)
        runs = {g: m.mean(axis=1, keepdims=True) for g, m in scores.items()}
        point, interval = seeded_intervals(runs, aggregate, task_bootstrap=False)
        order = sorted(runs, key=lambda g: point[g][1])
        planners = {r["group"] for r in data["rows"] if r["env"] == env_id and r["kind"] == "planner"}
        colours = {**group_colours(order), **{g: "0.4" for g in order if g in planners}}
        counts = sorted({len(m) for g, m in scores.items() if g not in planners})
        fig, axes = plt.subplots(1, len(AGGREGATES), figsize=(13, 1.9 + 0.28 * len(order)), sharey=True,
                                 layout="constrained")
        for i, (ax, name) in enumerate(zip(axes, AGGREGATES)):
            for y, group in enumerate(order):
                low, high = interval[group][:, i]
                ax.barh(y, high - low, left=low, height=0.6, color=colours[group], alpha=0.75)
                ax.vlines(point[group][i], y - 0.3, y + 0.3, color="k", alpha=0.6)
            ax.set_title(name)
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.grid(True, axis="x", alpha=0.25)
            ax.spines[["top", "right", "left"]].set_visible(False)
            ax.tick_params(axis="y", length=0)
        axes[0].set_yticks(range(len(order)), order)
        for ax in axes[1:3]:
            ax.axvline(1.0, color="k", lw=0.8, ls=":")
        fig.supxlabel(f"run's mean return / {_reference_name(data, env_id)}'s (optimality gap: the mean shortfall "
                      "below 1)",
                      fontsize=10)
        runs_per_group = "-".join(map(str, (counts[0], counts[-1]) if len(counts) > 1 else counts)) or "no"
        title = (f"{env_id} ({evaluated_on(data, env_id)}): aggregates over runs, 95% bootstrap CI over a "
                 f"group's runs ({runs_per_group} per agent group); a planner: one run")
        fig.suptitle(_wrapped(title, 13), fontsize=10)
        fig.savefig(out / f"aggregates_{env_id.split('/')[-1]}.png", dpi=120)
        plt.close(fig)


def _reference_name(data: dict, env_id: str) -> str:
    """How a figure names the env's reference planner: "RNN planner" (the default), else its group."""
    group = reference_of(data, env_id)
    return "RNN planner" if group == REFERENCE else group


def per_task_figure(data: dict, out: Path):
    """Per env: each agent group's return on every evaluation task (mean over its seeds) against the reference
    planner's (the RNN planner unless the evaluation chose another; named in the labels) on the same task;
    above the diagonal (red) the agent beats the planner there; x: a task the planner misses (not on target
    over the final second); triangle: a task whose target leaves its arm's reach for part of the episode
    (``reach_excess`` > 0: no controller tracks it to the end)."""
    plt = _pyplot()

    _checked(data)
    for env_id in sorted({r["env"] for r in data["runs"]}):
        reference = next((p for p in data.get("planners", []) if p["env"] == env_id
                          and p["group"] == reference_of(data, env_id)), None)
        groups = sorted({r["group"] for r in data["runs"] if r["env"] == env_id and r.get("eval_returns")})
        if reference is None or not groups:
            continue
        planner = np.array(reference["eval_returns"])
        stalled = np.array(reference["eval_success"]) < 1  # the planner ends off target (or stops) there
        excess = next((t["reach_excess"] for t in data.get("tasks", []) if t["env"] == env_id), [])
        far = np.array(excess, dtype=float) > 0 if len(excess) == len(planner) else np.zeros(len(planner), bool)
        cols = min(len(groups), 5)
        rows = -(-len(groups) // cols)
        width = max(3.5 * cols, 6.0)
        fig, axes = plt.subplots(rows, cols, figsize=(width, 1.2 + 3.5 * rows), squeeze=False, sharex=True,
                                 sharey=True, layout="constrained")
        agents = {}
        for group in groups:
            runs = [r["eval_returns"] for r in data["runs"] if r["env"] == env_id and r["group"] == group]
            n = min(len(planner), *(len(v) for v in runs))
            agents[group] = np.mean([v[:n] for v in runs], axis=0)
        values = np.concatenate([planner, *agents.values()])
        pad = 0.05 * (np.ptp(values) or 1.0)
        low, high = values.min() - pad, values.max() + pad  # shared by every panel
        for ax, (group, agent) in zip(axes.flat, agents.items()):
            n = len(agent)
            better, off, beyond = agent > planner[:n], stalled[:n], far[:n]
            for shape, marker in ((~off & ~beyond, "o"), (~off & beyond, "^"), (off, "x")):
                if shape.any():
                    ax.scatter(planner[:n][shape], agent[shape], s=12, c=np.where(better[shape], "C3", "C0"),
                               marker=marker)
            ax.set_title(f"{_wrapped(group, 3.2, 8)}\nabove the planner on {better.sum()}/{n}: "
                         f"{(better & off).sum()} of its {off.sum()} misses,\n"
                         f"{(better & beyond).sum()} of the {beyond.sum()} tasks out of reach", fontsize=8)
        for i, ax in enumerate(axes.flat):
            ax.plot([low, high], [low, high], color="k", lw=0.8, ls=":")
            ax.set(xlim=(low, high), ylim=(low, high))
            ax.grid(alpha=0.3)
            if i >= len(groups):
                ax.set_visible(False)
            elif i + cols >= len(groups):  # the lowest panel of its column: its x axis is labelled
                ax.xaxis.set_tick_params(labelbottom=True)
                ax.set_xlabel(f"{_reference_name(data, env_id)}'s return", fontsize=8)
        for ax in axes[:, 0]:
            ax.set_ylabel("agent's return (mean over seeds)", fontsize=8)
        title = (f"{env_id} ({evaluated_on(data, env_id)}): per evaluation task, agent against the "
                 f"{_reference_name(data, env_id)} (red: agent higher; x: a task the planner misses; triangle: its "
                 "target leaves the arm's reach)")
        fig.suptitle(_wrapped(title, width), fontsize=10)
        fig.savefig(out / f"per_task_{env_id.split('/')[-1]}.png", dpi=120)
        plt.close(fig)
