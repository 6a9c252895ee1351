"""The benchmark's statistics, on plain arrays: means and IQMs with rliable's 95% bootstrap intervals over
runs (the unit of evidence: a training seed), paired differences to a reference, probabilities of
improvement, and the training cost rate. No file, env or table here."""

from __future__ import annotations

import numpy as np

from evaluate.agents.metrics import INF


def ci95(samples, axis: int = 0, bootstrap: bool = False, n_boot: int = 2000):
    """(mean, low, high) of the mean along ``axis``: t-interval, or a percentile bootstrap (``bootstrap``
    or when scipy is missing; it stays inside the data's range, which reads better on curves)."""
    x = np.asarray(samples, dtype=float)
    n, mean = x.shape[axis], x.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)
    try:
        from scipy import stats
    except ImportError:
        bootstrap = True
    if bootstrap:
        idx = np.random.default_rng(0).integers(0, n, size=(n_boot, n))
        boot = np.take(x, idx, axis=axis).mean(axis=axis + 1)
        return mean, np.percentile(boot, 2.5, axis=axis), np.percentile(boot, 97.5, axis=axis)
    half = stats.t.ppf(0.975, n - 1) * x.std(axis=axis, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half


def iqm_ci(scores, aggregate: str = "iqm", task_bootstrap: bool = True) -> tuple[float, float, float]:
    """rliable's interquartile mean (or ``aggregate="mean"``) of a (runs, tasks) score matrix with its 95%
    stratified-bootstrap interval (Agarwal et al. 2021): the runs resampled within each task, and the tasks
    too (``task_bootstrap``). The columns must be different tasks: the benchmark's evaluation episodes are
    draws from one task distribution, so its rows use ``interval_table`` (the runs as the unit) instead."""
    from rliable import metrics as rly_metrics

    function = {"iqm": rly_metrics.aggregate_iqm, "mean": rly_metrics.aggregate_mean}[aggregate]
    scores = np.asarray(scores, dtype=float)
    point, interval = seeded_intervals({"g": scores}, lambda x: np.array([function(x)]),
                                       task_bootstrap=task_bootstrap and scores.shape[1] > 1)
    return float(point["g"][0]), float(interval["g"][0, 0]), float(interval["g"][1, 0])


def seeded_intervals(score_dict, function, task_bootstrap: bool = True, reps: int = 2000):
    """rliable's get_interval_estimates, the same intervals on every run. rliable's StratifiedBootstrap draws
    its indices from numpy's global generator (np.random.choice), not from the random_state it is handed:
    that global generator is seeded here and restored afterwards. (arch warns that RandomState is
    deprecated: that warning is silenced.)"""
    import warnings

    from rliable import library as rly

    global_state = np.random.get_state()
    np.random.seed(0)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            return rly.get_interval_estimates(score_dict, function, reps=reps, task_bootstrap=task_bootstrap,
                                              random_state=np.random.RandomState(0))
    finally:
        np.random.set_state(global_state)


def iqm(x) -> float:
    """rliable's interquartile mean (``metrics.aggregate_iqm``: scipy's trim_mean cutting int(n / 4) values
    at each end) of a vector, without scipy's per-call overhead (it runs inside every bootstrap replicate).
    With 3 values nothing is cut: the IQM of 3 runs is their mean."""
    x = np.sort(np.asarray(x, dtype=float).ravel())
    cut = int(0.25 * len(x))
    return float(x[cut:len(x) - cut].mean())


def interval_table(columns: dict, iqm_of=()) -> dict:
    """Per named column of scores (a group's runs' scores on one metric, one per run; or a planner's
    per-task values) its mean (``iqm_of``: its IQM) with rliable's 95% percentile bootstrap interval over the
    rows: ``get_interval_estimates`` on the (rows x columns) score matrix, whose stratified bootstrap
    resamples the rows of each column on their own, so each column's interval is that of its own rows x 1
    matrix (one rliable call for every metric of a group). A column with a NaN: NaN throughout; fewer than 2
    rows: NaN intervals. n rows have C(2n - 1, n) distinct resamples (10 for 3), and the 95% percentile
    interval of 3 runs is in effect the range of their scores: read it as that."""
    names = list(columns)
    matrix = np.array([np.asarray(columns[k], dtype=float).ravel() for k in names], dtype=float).T.reshape(-1, len(names))
    nan3 = (float("nan"),) * 3
    out = dict.fromkeys(names, nan3)
    keep = [i for i in range(len(names)) if len(matrix) and not np.isnan(matrix[:, i]).any()]
    if not keep:
        return out
    sub, trimmed = matrix[:, keep], [names[i] in iqm_of for i in keep]

    def aggregate(a):
        return np.array([iqm(a[:, j]) if trimmed[j] else a[:, j].mean() for j in range(a.shape[1])])

    point = aggregate(sub)
    if len(sub) < 2:
        lo = hi = np.full(len(keep), np.nan)
    else:
        _, interval = seeded_intervals({"g": sub}, aggregate, task_bootstrap=False)
        lo, hi = interval["g"]
    for j, i in enumerate(keep):
        out[names[i]] = (float(point[j]), float(lo[j]), float(hi[j]))
    return out


def over_runs(scores, aggregate: str = "mean", clip=(-INF, INF)) -> tuple[float, float, float]:
    """A group's aggregate (``"mean"`` or ``"iqm"``) of its runs' scores, one per run, with rliable's 95%
    bootstrap interval over the runs (a runs x 1 score matrix: one task, the env's random-task distribution;
    ``interval_table``)."""
    return clipped(interval_table({"x": scores}, ("x",) if aggregate == "iqm" else ())["x"], clip)


def clipped(values, clip) -> tuple[float, float, float]:
    """(point, low, high) with the interval's ends clipped to ``clip`` (a rate's to [0, 1])."""
    point, lo, hi = values
    return point, float(np.clip(lo, *clip)), float(np.clip(hi, *clip))


def paired_per_seed(agent, reference) -> np.ndarray:
    """Per run (seed) s: d_s = mean over the tasks both have of (run s's return - the reference's)."""
    agent = np.atleast_2d(np.asarray(agent, dtype=float))
    reference = np.asarray(reference, dtype=float).ravel()
    n = min(agent.shape[1], len(reference))
    return (agent[:, :n] - reference[None, :n]).mean(axis=1)


def paired_difference(agent, reference, n_boot: int = 2000) -> tuple[float, float, float]:
    """The paired difference of a (runs, tasks) return matrix to a reference's returns on the same tasks.
    Several runs (seeds): the mean of ``paired_per_seed`` with its 95% interval over the seeds (the unit of
    evidence: a seed's own effect is in every one of its tasks, so an interval over tasks would hide it).
    One run (a deterministic planner against another): the mean over tasks of the task-wise difference with
    a 95% percentile bootstrap over the tasks."""
    agent = np.atleast_2d(np.asarray(agent, dtype=float))
    if agent.shape[0] > 1:
        return over_runs(paired_per_seed(agent, reference))
    n = min(agent.shape[1], np.size(reference))
    diff = agent[0, :n] - np.asarray(reference, dtype=float).ravel()[:n]
    idx = np.random.default_rng(0).integers(0, len(diff), size=(n_boot, len(diff)))
    boot = diff[idx].mean(axis=1)
    return float(diff.mean()), float(np.percentile(boot, 2.5)), float(np.percentile(boot, 97.5))


def _improvement(x, y) -> float:
    """rliable's ``probability_of_improvement`` of runs x 1 matrices, vectorised: the mean over the pairs of
    runs of 1 if x > y, 1/2 if equal (the Mann-Whitney U statistic over n_x n_y; rliable's 1/2 for identical
    arrays is the same number)."""
    a, b = np.asarray(x, dtype=float).ravel()[:, None], np.asarray(y, dtype=float).ravel()[None, :]
    return float(np.mean((a > b) + 0.5 * (a == b)))


def two_groups(x, y) -> dict:
    """Two groups' run scores (independent seeds): ``difference``, mean(x) - mean(y), and
    ``probability_of_improvement``, rliable's P(X > Y) (the point from ``rliable.metrics``), each with a 95%
    bootstrap interval from one rliable call resampling each group's runs independently
    (StratifiedIndependentBootstrap). NaN intervals when ``x`` has fewer than 2 runs (``y`` may be one
    deterministic run, a planner: then only x varies)."""
    from rliable import metrics as rly_metrics

    x, y = (np.asarray(v, dtype=float).ravel()[:, None] for v in (x, y))
    nan3 = (float("nan"),) * 3
    if not len(x) or not len(y) or np.isnan(x).any() or np.isnan(y).any():
        return {"difference": nan3, "probability_of_improvement": nan3}
    point = (float(x.mean() - y.mean()), float(rly_metrics.probability_of_improvement(x, y)))
    if len(x) < 2:
        return {"difference": (point[0], *nan3[:2]), "probability_of_improvement": (point[1], *nan3[:2])}
    _, interval = seeded_intervals({"g": [x, y]}, lambda a, b: np.array([a.mean() - b.mean(), _improvement(a, b)]))
    lo, hi = interval["g"]
    return {"difference": (point[0], float(lo[0]), float(hi[0])),
            "probability_of_improvement": (point[1], float(lo[1]), float(hi[1]))}


def nanmean(values) -> float:
    """The mean of the finite values (NaN if there are none), without numpy's empty-slice warning."""
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if len(x) else float("nan")


def cost_rate(stats: dict) -> float:
    """Safety Gym's cost rate of a run: its cumulative training cost (every violating step's cost, of every
    kind: ``train_violations``) over its cumulative training steps; NaN for a run that took no
    env step (imitation only)."""
    steps = float(stats.get("timesteps") or 0.0)
    return float(stats["train_violations"]) / steps if steps > 0 else float("nan")
