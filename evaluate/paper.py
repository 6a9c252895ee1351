"""The main job: every paper scenario through every planner, with metrics, figures and a summary table."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from dualarm_env import ROBOTS
from evaluate import figures
from evaluate.scenarios import CONTROL_DT, run_scenario
from planners import PLANNERS

PAPER_NOISE_COVARIANCES = (2, 10, 20, 50)  # Section III-A-4: white noise on the joint-velocity feedback
NOISE_SCENARIO = ("modular", "tracking")  # where the paper adds the noise
SNAPSHOT_TIMES = {"baxter": (0.0, 5.0, 10.0, 15.0)}  # Fig. 11's instants, per robot rendered
VIDEO_FPS = 10.0  # the animation of each rendered run


@dataclass(frozen=True)
class RunSpec:
    robot: str
    scenario: str
    planner: str
    duration: float
    noise: float = 0.0  # standard deviation (rad/s) = sqrt(covariance)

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
    ("modular", "tracking", "rnn", "noise"): "max stable error ||e|| <= 0.02 m at covariance 50 (Fig. 7)",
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
- **JMPI.** Whether it breaks a limit depends on its null-space gain (not given in the paper). With gain 5
  and influence D + 0.1 m it keeps D in every scenario, breaks a joint limit in the regulation scenario
  and on Baxter, and stays inside the limits in the two-circle scenario, where the paper's Fig. 6 shows
  violations. We report what we measure; we did not tune it to match.
- **Noise.** The paper gives covariances (2, 10, 20, 50) without units or sampling rate; we add white
  noise of that variance (rad/s)^2 to the RNN's joint-velocity feedback once per 1 ms tick. See the
  noise rows for how the largest error after 1 s compares with the paper's 0.02 m at each level.
- **Baxter's circles make the arms cross** once per period (x1d and x2d are opposite points of one circle).
  `circles` is the paper's reading (the left hand tracks x1d; the env's arm 1 is the right arm, on x2d).
  No start with both hands on target at t = 0 can be tracked past 3.9 s there
  (`scripts/baxter_continuation.py`: every continuous motion with D and the limits held dead-ends), so
  the start is the first configuration of a branch that runs from 3.7 to 16.4 s: the hands start 0.24 m
  off and are on target by ~3.5 s, then RNN and QP track to the end of the 15 s with D and the limits
  held. The next crossing (~16 s) needs a reconfiguration (`scripts/baxter_reconfiguration.py`: the
  least departure found costs the hands up to 0.45 m for ~3 s). In the previous reading
  (`circles_right_first`) every planner that keeps D and the limits stalls at the crossing (~8.7 s; the
  continuations all dead-end at 8.8 s); JMPI keeps tracking only by driving a joint past its limit.
"""


def _fmt(x):
    return f"{x:.2e}" if isinstance(x, float) else str(x)


def summary_markdown(results) -> str:
    """The results table, with the paper's reported values beside ours."""
    lines = [
        "| run | steady error arm 1 / arm 2 (m) | max error after 1 s (m) | min distance (m) / D | joint-limit excess (rad) | max commanded speed (rad/s) | median tick (us) | paper reports |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        m = r.metrics
        key = (m["robot"], m["scenario"], m["planner"]) + (("noise",) if m["noise_std_rad_s"] else ())
        paper = PAPER_VALUES.get(key, "" if m["planner"] != "qp" else "(reference: exact QP each tick)")
        ss = " / ".join(_fmt(x) for x in m["steady_state_error_m"])
        mx = " / ".join(_fmt(x) for x in m["max_error_after_settle_m"])
        lines.append(
            f"| {name} | {ss} | {mx} | {m['min_distance_m']:.4f} / {m['safety_distance_m']} | "
            f"{m['joint_limit_violation_rad']:.3f} | {m['max_joint_speed_rad_s']:.2f} | "
            f"{m['step_time_us']['median']:.0f} | {paper} |"
        )
    rendered = [name for name, r in results.items() if r.frames is not None]
    media = "".join(f"- {name}: [snapshots]({name}/snapshots.png), [animation]({name}/animation.mp4)\n"
                    for name in rendered)
    media = f"\nPyBullet snapshots (Fig. 11 style) and animations, targets drawn (arm 1 red, arm 2 blue):\n{media}" if media else ""
    return "\n".join(lines) + "\n" + media + EXPLANATIONS
