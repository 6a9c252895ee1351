"""One task, side by side: a trained agent against a planner, as a snapshot strip (and a video).

    python -m evaluate strip --run RUN_DIR [--planner rnn] [--seed 100000] [--times 0 2 4 6 8 10]
                             [--out results/strip] [--video]

Each policy acts in its own env (the agent in the one it trained in: its shield and residual planner; the
planner unshielded, or behind the RNN shield as ``NAME+shield``) on the same held-out task (``task_split=
"eval"``, reset seed ``--seed``), rendered with PyBullet at the control steps nearest ``--times``. Writes
``strip.png`` (a row per policy, its return and when it stalled in the row's title), ``strip.json`` (each
row's episode metrics, the seed and times, where and when it was made) and with ``--video`` ``strip.mp4``
(the two episodes side by side, every control step). A MuJoCo env (the dynamic tracks) renders where an
OpenGL backend is named: ``MUJOCO_GL=egl python -m evaluate strip ...``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dualarm_env.robots.spec import TARGET_COLOUR_NAMES
from dualarm_env.validation import writable_folder
from evaluate.agents.rollouts import SEED_BASE, TASK_SPLIT, planner_group, planner_spec, rollout

VIDEO_FPS = 25.0  # the control rate of the built-in robots: real time


def strip_rows(rows, seed: int, times, video: bool = False) -> list[dict]:
    """Roll out each ``(label, env, policy)`` of ``rows`` on ``seed``, rendering at the control steps nearest
    ``times`` (s; every step with ``video``): each row's episode (``rollout``'s metrics, its ``frames``) and
    label."""
    out = []
    for label, env, policy in rows:
        dt = env.unwrapped.control_dt
        steps = range(env.spec.max_episode_steps + 1) if video else [round(t / dt) for t in times]
        episode = rollout(env, policy, seed, frames_at=steps)
        out.append({"label": label, "control_dt": dt, "max_steps": env.spec.max_episode_steps, **episode})
    return out


def _nearest(frames: dict, step: int):
    """The frame at ``step``, else the last one before it (the episode ended earlier)."""
    return frames[max(k for k in frames if k <= step)]


def outcome(episode: dict) -> str:
    """How the episode went, in a few words: when it stalled, and how it ended if before its last step."""
    words = [f"stalled at {episode['stall_time']:.1f} s" if episode["stalled"] else "never stalled"]
    if episode["length"] < episode["max_steps"]:
        why = " by a collision" if episode["collisions"] else " on a joint limit" if episode["joint_limit_violations"] else ""
        words.append(f"ended at {episode['length'] * episode['control_dt']:.1f} s{why}")
    return ", ".join(words)


def write_strip(episodes: list[dict], times, path: Path, title: str = "") -> None:
    """A row of frames at ``times`` per episode, headed by its label, return and stall (a line above the row:
    a rotated label beside it overflows the row's height)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(2.8 * len(times), 2.9 * len(episodes)), layout="constrained")
    for band, episode in zip(np.atleast_1d(fig.subfigures(len(episodes), 1)), episodes):
        dt, frames = episode["control_dt"], episode["frames"]
        band.suptitle(f"{episode['label']}: return {episode['return']:.1f}, {outcome(episode)}", fontsize=10,
                      x=0.01, ha="left")
        for ax, t in zip(np.atleast_1d(band.subplots(1, len(times))), times):
            step = round(t / dt)
            ax.imshow(_nearest(frames, step))
            ax.set_xticks([]), ax.set_yticks([])
            ended = step > episode["length"]
            ax.set_title(f"t = {t:g} s" + (" (ended)" if ended else ""), fontsize=9)
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_video(episodes: list[dict], path: Path, fps: float = VIDEO_FPS) -> None:
    """The episodes side by side, frame by frame (one that ended holds its last frame)."""
    from evaluate.figures import write_animation

    last = max(max(e["frames"]) for e in episodes)
    frames = [np.concatenate([_nearest(e["frames"], k) for e in episodes], axis=1) for k in range(last + 1)]
    write_animation(frames, path, fps)


def main(argv=None) -> int:
    from dualarm_env.plugins import import_robot_modules
    from dualarm_env.records import provenance
    from evaluate.agents.run_data import TrainedRun
    from planners.planner_registry import is_planner, planner_names
    from planners.policy import ExpertPolicy
    from train.methods import policy_env

    p = argparse.ArgumentParser(prog="python -m evaluate strip", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", type=Path, required=True, help="a finished run folder (its model.zip, config.yml)")
    p.add_argument("--planner", default="rnn", help="the planner beside it: NAME or NAME+shield (default rnn)")
    p.add_argument("--seed", type=int, default=SEED_BASE, help=f"the task's reset seed (default {SEED_BASE})")
    p.add_argument("--times", type=float, nargs="+", default=[0, 2, 4, 6, 8, 10], help="instants (s) shown")
    p.add_argument("--out", type=Path, default=Path("results/strip"), help="output folder")
    p.add_argument("--video", action="store_true", help="also strip.mp4, both episodes side by side")
    p.add_argument("--import", dest="imports", action="append", default=[], metavar="MODULE",
                   help="import this module first (repeatable): the run's robot, if of your own")
    args = p.parse_args(argv)
    import_robot_modules(args.imports)
    if not (args.run / "config.yml").is_file():
        p.error(f"--run {args.run} is not a run folder (no config.yml)")
    name, shield = planner_spec(args.planner)
    if not is_planner(name):
        p.error(f"--planner must be one of {planner_names()} (or NAME+shield), got {args.planner!r}")
    if any(t < 0 for t in args.times):
        p.error(f"--times must be >= 0 s, got {args.times}")
    problem = writable_folder(args.out)
    if problem:
        p.error(f"--out: {problem}")
    run = TrainedRun.of(args.run)
    cfg = run.config
    agent_env = run.env(TASK_SPLIT, render_mode="rgb_array")
    planner_env = policy_env(cfg.env, shield, task_split=TASK_SPLIT, render_mode="rgb_array")
    rows = [(run.method.label, agent_env, run.policy()),
            (planner_group(args.planner), planner_env, ExpertPolicy(planner_env, planner=name))]
    horizon = agent_env.spec.max_episode_steps * agent_env.unwrapped.control_dt
    times = [t for t in args.times if t <= horizon]
    episodes = strip_rows(rows, args.seed, times, video=args.video)
    for env in (agent_env, planner_env):
        env.close()
    args.out.mkdir(parents=True, exist_ok=True)
    write_strip(episodes, times, args.out / "strip.png", f"{cfg.env}, task seed {args.seed} (targets: arm 1 {TARGET_COLOUR_NAMES[0]}, arm 2 {TARGET_COLOUR_NAMES[1]})")
    if args.video:
        write_video(episodes, args.out / "strip.mp4")
    summary = {"env": cfg.env, "run": str(args.run), "planner": args.planner, "seed": args.seed,
               "task_split": TASK_SPLIT, "times": times, "provenance": provenance(),
               "rows": [{k: v for k, v in e.items() if k != "frames"} for e in episodes]}
    (args.out / "strip.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
    for e in episodes:
        print(f"{e['label']}: return {e['return']:.1f}, {outcome(e)}")
    print(f"wrote {args.out}/")
    return 0
