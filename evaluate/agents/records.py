"""The typed data of python -m evaluate agents between rl_benchmark.json and its tables: an evaluated
episode, a trained run's and a planner's per-task record, a summary row and a comparison. A trained run's
identity is its method (``train.methods.Method``, canonical: one solver is one group whatever alias trained
it), never its group's text, which is only shown; each type reads and writes the dicts the files hold."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from evaluate.agents.metrics import PER_TASK
from evaluate.agents.rollouts import planner_of_group
from train.methods import Method

TRAINING_STATS = ("train_violations", "train_violations_per_1k_episodes", "train_violating_episodes",
                  "train_violating_episode_fraction", "wall_time", "train_collisions",
                  "train_joint_limit_violations", "timesteps", "late_eval_return", "late_eval_rise")  # training_stats


def method_of(entry: dict) -> Method:
    """The canonical method of a run's record, episode or row: its recorded fields (``method``), else read
    back from its group's label (a file written before the records held their method); a ValueError if it
    has neither (a planner's)."""
    fields = entry.get("method")
    if not isinstance(fields, dict):
        return Method.from_label(entry["group"]).canonical()
    unset = {k for k, v in fields.items() if isinstance(v, float) and math.isnan(v)}  # JSON's null, read as NaN
    return Method(**{k: None if k in unset else v for k, v in fields.items()}).canonical()


def method_fields(method: Method) -> dict:
    """A method as the records store it (``method``: its fields)."""
    return asdict(method)


def identity(entry: dict) -> Method | str:
    """What a row or record stands for: a trained run's canonical method, or a planner's group ("planner
    rnn"; also a row whose group no method labels, kept as the file had it)."""
    if entry.get("kind") == "planner":
        return entry["group"]
    try:
        return method_of(entry)
    except (ValueError, TypeError):
        return entry["group"]


@dataclass(frozen=True)
class Episode:
    """One evaluated episode (a line of episodes.csv): whose it is and the rollout's numbers (``rollout``)."""

    env: str
    kind: str  # "agent" or "planner"
    group: str
    run: str  # an agent's run folder, a planner's name
    values: dict
    method: Method | None = None  # an agent's (canonical)

    @classmethod
    def of(cls, entry: dict) -> Episode:
        """An episode from its dict (``as_dict``'s layout)."""
        head = ("env", "kind", "group", "run", "method")
        method = None if entry["kind"] == "planner" else method_of(entry)
        return cls(entry["env"], entry["kind"], entry["group"], entry["run"],
                   {k: v for k, v in entry.items() if k not in head}, method)

    def as_dict(self) -> dict:
        """The episode as episodes.csv holds it."""
        return {"env": self.env, "kind": self.kind, "group": self.group, "run": self.run, **self.values}


@dataclass(frozen=True)
class RunRecord:
    """A trained run as rl_benchmark.json's ``runs`` holds it: its per-task results (PER_TASK's lists) and
    training numbers (``training_stats``'s)."""

    env: str
    method: Method
    run: str
    seed: float | None
    command: str | None
    per_task: dict[str, list]
    training: dict[str, float]

    @classmethod
    def of(cls, entry: dict) -> RunRecord:
        """A run's record from the file's dict (its method: ``method_of``)."""
        return cls(entry["env"], method_of(entry), str(entry.get("run", "")), entry.get("seed"), entry.get("command"),
                   {k: entry[k] for k in PER_TASK if k in entry},
                   {k: entry[k] for k in TRAINING_STATS if k in entry})

    @property
    def returns(self) -> list:
        return self.per_task.get("eval_returns", [])


@dataclass(frozen=True)
class PlannerRecord:
    """A planner as rl_benchmark.json's ``planners`` holds it: its group ("planner rnn") and per-task results."""

    env: str
    group: str
    per_task: dict[str, list]

    @classmethod
    def of(cls, entry: dict) -> PlannerRecord:
        return cls(entry["env"], entry["group"], {k: entry[k] for k in PER_TASK if k in entry})

    @property
    def returns(self) -> list:
        return self.per_task.get("eval_returns", [])


@dataclass
class Row:
    """A summary row (rl_benchmark.json's ``rows``, agents.csv's lines): whose it is (``method`` for agents),
    then its named columns (metrics with their intervals, per-run lists, training numbers) in file order."""

    env: str
    kind: str  # "agent" or "planner"
    group: str
    runs: int
    episodes: int
    ci_over: str  # "runs" or "tasks"
    seeds: list
    method: Method | None = None
    columns: dict = field(default_factory=dict)

    @classmethod
    def of(cls, entry: dict) -> Row:
        """A row from the file's dict (a row the file kept without records: its method from ``identity``)."""
        head = ("env", "kind", "group", "runs", "episodes", "ci_over", "seeds", "shielded")
        method = identity(entry)
        return cls(entry["env"], entry.get("kind", "agent"), entry["group"], entry.get("runs", 0),
                   entry.get("episodes", 0), entry.get("ci_over", "runs"), entry.get("seeds", []),
                   method if isinstance(method, Method) else None,
                   {k: v for k, v in entry.items() if k not in head})

    @property
    def shielded(self) -> bool:
        """Whether the row's policy acts through a shield (its method's field; a planner's group says so:
        ``rollouts.planner_group``)."""
        if self.method is None:
            return self.kind == "planner" and planner_of_group(self.group)[1] != "none"
        return self.method.shielded

    @property
    def identity(self) -> Method | str:
        return self.group if self.method is None else self.method

    def as_dict(self) -> dict:
        """The row as the files hold it."""
        return {"env": self.env, "kind": self.kind, "group": self.group, "runs": self.runs, "episodes": self.episodes,
                "ci_over": self.ci_over, "seeds": self.seeds, "shielded": self.shielded, **self.columns}


@dataclass(frozen=True)
class Comparison:
    """A pair of methods the README compares on each env that has both, and what the pair asks."""

    x: Method
    y: Method
    question: str
