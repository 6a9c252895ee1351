"""The main job: every paper scenario through every planner, with metrics, figures and a summary table."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from dualarm_env import ROBOTS
from dualarm_env.records import load_average, provenance
from dualarm_env.robots.spec import TARGET_COLOUR_NAMES
from evaluate import figures
from evaluate.scenarios import CONTROL_DT, ON_TARGET, SETTLE_FRACTION, robot_with_scenario, run_scenario
from planners import PLANNERS, planner_names
from planners.planner_registry import is_planner

PAPER_NOISE_COVARIANCES = (2, 10, 20, 50)  # Section III-A-4: white noise on the joint-velocity feedback
NOISE_SCENARIO = ("modular", "tracking")  # where the paper adds the noise
SNAPSHOT_TIMES = {"baxter": (0.0, 5.0, 10.0, 15.0)}  # Fig. 11's instants, per robot rendered
VIDEO_FPS = 10.0  # the animation of each rendered run
PAPER_JSON = Path("docs/results/paper_metrics.json")  # the committed metrics of every paper run
README_TABLE = "<!-- paper table -->", "<!-- /paper table -->"  # the README's lines between are the table


@dataclass(frozen=True)
class RunSpec:
    robot: str
    scenario: str
    planner: str
    duration: float
    noise: float = 0.0  # standard deviation (rad/s) = sqrt(covariance)

    def __post_init__(self):
        """Unknown names are refused here, before any run of a job starts (ValueError naming the argument
        and its allowed values, from the registries now)."""
        robot_with_scenario(self.robot, self.scenario)
        if not is_planner(self.planner):  # a solver alias ("daqp") too
            raise ValueError(f"planner must be one of {planner_names()}, got {self.planner!r}")

    @property
    def name(self) -> str:
        noise = f"_noise{self.noise**2:g}" if self.noise else ""
        return f"{self.robot}_{self.scenario}_{self.planner}{noise}"


def paper_runs(duration: float | None = None) -> list[RunSpec]:
    """Section III: every registered robot's scenarios through every planner, at the paper's run length
    (or ``duration``), and the velocity-feedback noise of the modular circles at the paper's four levels."""
    runs = []
    for robot_name, robot in ROBOTS.items():
        for name, scenario in robot.scenarios.items():
            runs += [RunSpec(robot_name, name, pl, duration or scenario.duration) for pl in PLANNERS]
            if (robot_name, name) == NOISE_SCENARIO:
                runs += [RunSpec(robot_name, name, "rnn", duration or scenario.duration, math.sqrt(c))
                         for c in PAPER_NOISE_COVARIANCES]
    return runs


def execute(runs: list[RunSpec], out: Path, figures_on: bool = True):
    """Run each spec, write ``out/<name>/metrics.json`` (+ figure), then the comparison figures and
    ``out/summary.md``. Returns the results by run name."""
    out.mkdir(parents=True, exist_ok=True)
    total = sum(round(r.duration / CONTROL_DT) for r in runs)
    results = {}
    with tqdm(total=total, unit="tick", desc="paper scenarios", mininterval=2.0) as bar:
        for spec in runs:
            bar.set_postfix_str(spec.name)
            results[spec.name] = run_one(spec, out / spec.name, figures_on, bar.update)
    if figures_on:
        _comparison_figures(results, out)
    (out / "summary.md").write_text(summary_markdown(results))
    return results


def paper_metrics(results, machine: dict | None = None, job: dict | None = None) -> dict:
    """paper_metrics.json: the machine and commit (``records.provenance``, taken before the runs; the load
    average is added at the end), the job's ``job`` facts (wall-clock, figures or not), the definitions the
    metrics use, and every run's metrics (its ``metrics.json``) by run name, in the order run."""
    machine = dict(machine or provenance())
    machine["load_average_end"] = load_average()
    return {"made_by": "python -m evaluate --json", "machine": machine, "job": dict(job or {}),
            "settle_fraction": SETTLE_FRACTION, "on_target_m": ON_TARGET,
            "runs": {name: r.metrics for name, r in results.items()}}


def write_paper_metrics(results, path: Path, machine: dict | None = None, job: dict | None = None) -> dict:
    data = paper_metrics(results, machine, job)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    return data


def run_one(spec: RunSpec, folder: Path, figures_on: bool = True, progress=None):
    """One run: ``folder/metrics.json``, and with figures ``run.png`` and, for rendered robots (Baxter),
    ``snapshots.png`` (Fig. 11's instants) and ``animation.mp4`` of the whole run."""
    rendered = figures_on and spec.robot in SNAPSHOT_TIMES and not spec.noise
    snapshots = tuple(t for t in SNAPSHOT_TIMES.get(spec.robot, ()) if t <= spec.duration) if rendered else ()
    result = run_scenario(spec.robot, spec.scenario, spec.planner, spec.duration, spec.noise, progress=progress,
                          snapshot_times=snapshots, video_fps=VIDEO_FPS if rendered else 0.0)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "metrics.json").write_text(json.dumps(result.metrics, indent=2))
    if figures_on:
        figures.run_figure(result, folder / "run.png")
    if result.frames is not None:
        figures.snapshot_figure(result.frames["snapshots"], folder / "snapshots.png", spec.name)
        figures.write_animation(result.frames["video"], folder / "animation.mp4", VIDEO_FPS)
    return result


def _comparison_figures(results, out: Path):
    groups = {
        "jmpi_vs_rnn_regulation.png": ("modular_regulation_rnn", "modular_regulation_jmpi"),
        "jmpi_vs_rnn_tracking.png": ("modular_tracking_rnn", "modular_tracking_jmpi"),
        "noise.png": tuple(k for k in results if k.startswith("modular_tracking_rnn")),
        "baxter_planners.png": tuple(f"baxter_circles_{planner}" for planner in PLANNERS),
        "baxter_planners_right_first.png": tuple(f"baxter_circles_right_first_{planner}" for planner in PLANNERS),
    }
    for filename, names in groups.items():
        chosen = [results[n] for n in names if n in results]
        if len(chosen) > 1:
            figures.comparison_figure(chosen, out / filename, filename[:-4].replace("_", " "))
    for name in ("baxter_circles_rnn", "baxter_circles_qp"):
        if name in results:
            figures.joint_range_figure(results[name], out / f"{name}_joint_ranges.png")


PAPER_VALUES = {
    ("modular", "regulation", "rnn"): "stable errors ~4e-4 / ~1e-5 m; D held; solution error -> 0 in < 0.5 s",
    ("modular", "tracking", "rnn"): "stable errors < 2e-4 m; D and all limits held",
    ("modular", "tracking", "jmpi"): "converges and avoids collision, but violates the joint limits (Fig. 6)",
    ("modular", "regulation", "jmpi"): "(not run in the paper)",
    ("modular", "tracking", "rnn", "noise", 50): "max stable error ||e|| <= 0.02 m at covariance 50 (Fig. 7)",
    ("baxter", "circles", "rnn"): "stable errors ~1e-3 / ~6e-4 m; distance held at 0.2 m; solution error < 0.3 s",
}


EXPLANATIONS = """
Where our numbers differ from the paper's, and why:
- **Our geometry is not the paper's.** The modular robot's DH table is not in the paper's text, Baxter's
  arm-2 start is a typo there, and the paper does not say which Baxter arm is arm 1 (README, "Robot
  models"). Distances, joint ranges and the moments when the collision rows switch on follow from our choices.
- **Steady errors.** The RNN's error is lag behind the moving optimum and scales with epsilon; ours is
  smaller than the paper's (it integrates eq. 14 with a stable semi-implicit step at 1 kHz and
  penalises the tracking slack exactly). The exact QP tracks to ~1e-5 m.
- **JMPI.** What it holds depends on its null-space gain and influence distance (neither given in the
  paper); ours are 5 and D + 0.1 m. Its rows above show, per scenario, its smallest key-point distance
  against D and how far it drives a joint past its limit; the paper's Fig. 6 shows joint-limit violations
  in the two-circle scenario. We report what we measure; we did not tune it to match.
- **Noise.** The paper gives covariances (2, 10, 20, 50) without units or sampling rate; we add white
  noise of that variance (rad/s)^2 to the RNN's joint-velocity feedback once per 1 ms tick. See the
  noise rows for how the largest error after 1 s compares with the paper's 0.02 m at each level.
- **Baxter's circles make the arms cross** once per period (x1d and x2d are opposite points of one circle).
  `circles` is the paper's reading (the left hand tracks x1d; the env's arm 1 is the right arm, on x2d).
  No start with both hands on target at t = 0 can be tracked past 3.9 s there
  (`scripts/baxter_continuation.py`: every continuous motion with D and the limits held dead-ends), so
  the start is the first configuration of a branch that runs from 3.7 to 16.4 s: the hands start 0.24 m
  off and reach their targets within the first 4 s ("on target from"), then RNN and QP track to the end of
  the 15 s with D and the limits held. The next crossing (~16 s) needs a reconfiguration (`scripts/baxter_reconfiguration.py`: the
  least departure found costs the hands up to 0.45 m for ~3 s). In the other reading
  (`circles_right_first`) every planner that keeps D and the limits stalls at the crossing (~8.7 s; the
  continuations all dead-end at 8.8 s); JMPI keeps tracking only by driving a joint past its limit.
"""


ROBOT_LABELS = {"modular": "modular", "baxter": "Baxter"}
SCENARIO_LABELS = {("modular", "tracking"): "two circles"}
PLANNER_LABELS = {"rnn": "RNN", "qp": "QP (daqp)", "jmpi": "JMPI"}
DISTANCE_TOLERANCE = 1e-3  # m: a smallest distance further below D than this is printed bold
LIMIT_TOLERANCE = 1e-3  # rad: a joint-limit excess above this is printed bold


def run_label(m: dict) -> str:
    """A run's name for people, from its metrics: robot, scenario, planner and noise covariance."""
    label = (f"{ROBOT_LABELS.get(m['robot'], m['robot'])} {SCENARIO_LABELS.get((m['robot'], m['scenario']), m['scenario'])}, "
             f"{PLANNER_LABELS.get(m['planner'], m['planner'])}")
    return label + (f", noise cov. {m['noise_std_rad_s'] ** 2:g}" if m["noise_std_rad_s"] else "")


def _pair(values, spec="{:.1e}"):
    return " / ".join("-" if x is None else spec.format(x) for x in values)


def _bold(text, flag):
    return f"**{text}**" if flag else text


def paper_value(m: dict) -> str:
    """What the paper reports for this run (PAPER_VALUES; a noise run by its covariance), "" if nothing."""
    noise = ("noise", round(m["noise_std_rad_s"] ** 2, 6)) if m["noise_std_rad_s"] else ()
    key = (m["robot"], m["scenario"], m["planner"], *noise)
    return PAPER_VALUES.get(key, "" if m["planner"] != "qp" else "(reference: exact QP each tick)")


def paper_table(runs: dict, names: bool = False, timing: bool = False) -> list[str]:
    """The results table, with the paper's reported values beside ours, from each run's metrics by run
    name (``paper_metrics.json``'s "runs"): the README's table, and with ``names`` (the run folders) and
    ``timing`` (the median planner tick) ``summary.md``'s. Bold: a smallest distance more than 1 mm below
    D, a joint more than 1 mrad past its limit, a commanded speed above the velocity limit. The paper's
    scope is arm against arm; the column after it, beyond that scope, is the deepest an arm went into the
    robot's own body (the whole-body collision model's checked pairs, dualarm_env/body.py)."""
    tick = " median tick (us) |" if timing else ""
    lines = [(f"| run | steady error arm 1 / arm 2 (m) | max error after 1 s (m) | on target (< {ON_TARGET * 100:g} cm) "
              f"from (s) | min distance (m) / D | joint-limit excess (rad) | max commanded speed (rad/s) | "
              f"arm in the body: deepest (cm) |{tick} paper reports |"),
             "|---|---|---|---|---|---|---|---|" + ("---|" if timing else "") + "---|"]
    for name, m in runs.items():
        excess = m["joint_limit_violation_rad"]
        excess = "0" if excess == 0 else _bold(f"{excess:.1e}" if excess < LIMIT_TOLERANCE else f"{excess:.3f}",
                                               excess > LIMIT_TOLERANCE)
        distance = _bold(f"{m['min_distance_m']:.4f}", m["min_distance_m"] < m["safety_distance_m"] - DISTANCE_TOLERANCE)
        speed = _bold(f"{m['max_joint_speed_rad_s']:.2f}", m["velocity_limit_violation_rad_s"] > 0)
        cells = [f"`{name}`" if names else run_label(m), _pair(m["steady_state_error_m"]),
                 _pair(m["max_error_after_settle_m"]), _pair(m.get("on_target_from_s", ()), "{:.1f}"),
                 f"{distance} / {m['safety_distance_m']:g}", excess, speed, _body(m),
                 *([f"{m['step_time_us']['median']:.0f}"] if timing else []), paper_value(m).replace("|", "\\|")]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _body(m: dict) -> str:
    """The deepest arm-against-body penetration (cm) of a run, "-" for metrics made before it was measured."""
    depth = m.get("max_body_penetration_m")
    return "-" if depth is None else "0" if depth == 0 else f"{100 * depth:.1f}"


def readme_blocks(data: dict) -> dict:
    """The README's marked blocks made from paper_metrics.json's content (for ``records.write_blocks``)."""
    return {README_TABLE: paper_table(data["runs"])}


def summary_markdown(results) -> str:
    """The results table, with the paper's reported values beside ours."""
    lines = paper_table({name: r.metrics for name, r in results.items()}, names=True, timing=True)
    rendered = [name for name, r in results.items() if r.frames is not None]
    media = "".join(f"- {name}: [snapshots]({name}/snapshots.png), [animation]({name}/animation.mp4)\n"
                    for name in rendered)
    colours = f"arm 1 {TARGET_COLOUR_NAMES[0]}, arm 2 {TARGET_COLOUR_NAMES[1]}"
    media = f"\nPyBullet snapshots (Fig. 11 style) and animations, targets drawn ({colours}):\n{media}" if media else ""
    return "\n".join(lines) + "\n" + media + EXPLANATIONS
