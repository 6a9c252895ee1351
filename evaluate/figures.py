"""Figures mirroring the paper's (Figs. 4-7, 9-10), drawn from run traces with matplotlib."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from dualarm_env import get_robot


def _limits(ax, low, high):
    ax.axhline(low, color="k", ls=":", lw=0.8)
    ax.axhline(high, color="k", ls=":", lw=0.8)


def run_figure(result, path: Path):
    """One run on eight panels as in Figs. 4/5/9: errors, distances, solution error, lambdas,
    joint velocities and angles with their limits, and snapshots of the arms."""
    tr, m = result.traces, result.metrics
    spec = get_robot(m["robot"])
    q_lower, q_upper, qdot_max = spec.limits
    t = tr["t"]
    fig, axes = plt.subplots(2, 4, figsize=(18, 8), layout="constrained")
    (a, b, c, d), (e, f, g, h) = axes
    a.semilogy(t, np.maximum(tr["error"], 1e-12), lw=1)
    a.set(title="(a) tracking error ||x_id - x_i|| (m)", xlabel="t (s)")
    a.legend(["arm 1", "arm 2"])
    b.plot(t, tr["min_distance"], lw=1, label="min key-point distance")
    b.axhline(spec.safety_distance, color="r", ls="--", lw=1, label=f"D = {spec.safety_distance} m")
    b.set(title="(b) minimum key-point distance (m)", xlabel="t (s)")
    b.legend()
    c.semilogy(t, np.maximum(tr["solution_error"], 1e-12), lw=0.8, label="||qdot - qdot*|| (rad/s)")
    c.semilogy(t, np.maximum(tr["residual"], 1e-12), lw=0.8, label="KKT residual")
    c.set(title="(c) solution error", xlabel="t (s)")
    c.legend()
    d.plot(t, tr["lambda1"], lw=0.8)
    d.set(title="(d) lambda_1", xlabel="t (s)")
    e.plot(t, tr["lambda2"], lw=0.8)
    e.set(title="(e) lambda_2 (all key-point pairs)", xlabel="t (s)")
    f.plot(t, tr["qdot"], lw=0.8)
    _limits(f, -qdot_max[0], qdot_max[0])
    f.set(title="(f) joint velocities (rad/s)", xlabel="t (s)")
    g.plot(t, tr["q"], lw=0.8)
    if np.allclose(q_lower, q_lower[0]) and np.allclose(q_upper, q_upper[0]):
        _limits(g, q_lower[0], q_upper[0])
    g.set(title="(g) joint angles (rad)", xlabel="t (s)")
    snapshot(spec, tr["q"], t, h)
    fig.suptitle(f"{m['robot']} / {m['scenario']} / {m['planner']}" + (f" / noise {m['noise_std_rad_s']:.3g}" if m["noise_std_rad_s"] else ""))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def snapshot(spec, qs, t, ax, count: int = 5):
    """(h) the arms drawn through their key points at a few instants, in the task plane (x-z for
    the planar robot, x-y seen from above for Baxter)."""
    axes = (0, 2) if spec.m == 2 else (0, 1)
    colors = plt.cm.viridis(np.linspace(0, 1, count))
    for color, i in zip(colors, np.linspace(0, len(qs) - 1, count).astype(int)):
        state = spec.kinematics.state(qs[i])
        for arm, style in zip(state.arms, ("-o", "--s")):
            pts = arm.key_points[:, axes]
            ax.plot(pts[:, 0], pts[:, 1], style, color=color, ms=3, lw=1.2)
        ax.plot([], [], color=color, label=f"t = {t[i]:.1f} s")
    ax.set(title="(h) snapshots (arm 1 solid, arm 2 dashed)", aspect="equal",
           xlabel="x (m)", ylabel="z (m)" if spec.m == 2 else "y (m)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1))  # beside: a flat panel is lower than it


def comparison_figure(results, path: Path, title: str):
    """Fig. 6/7 style: tracking-error norm and minimum distance of several runs on shared axes, one legend
    below both."""
    if not results:
        raise ValueError("results must hold at least one run, got none")
    columns = min(len(results) + 1, 4)
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 3.6 + 0.22 * -(-(len(results) + 1) // columns)),
                               layout="constrained")
    for r in results:
        label = r.metrics["planner"] + (f" noise {r.metrics['noise_std_rad_s']:.3g}" if r.metrics["noise_std_rad_s"] else "")
        a.semilogy(r.traces["t"], np.maximum(np.linalg.norm(r.traces["error"], axis=1), 1e-12), lw=1, label=label)
        b.plot(r.traces["t"], r.traces["min_distance"], lw=1, label=label)
    b.axhline(get_robot(results[0].metrics["robot"]).safety_distance, color="r", ls="--", lw=1, label="D")
    a.set(title="(a) ||e|| (m)", xlabel="t (s)")
    b.set(title="(b) minimum key-point distance (m)", xlabel="t (s)")
    fig.legend(*b.get_legend_handles_labels(), loc="outside lower center", ncol=columns, fontsize=9)
    fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def joint_range_figure(result, path: Path):
    """Fig. 10 style: each joint's angle against its accessible range (shaded), one row per arm."""
    spec = get_robot(result.metrics["robot"])
    q_lower, q_upper, _ = spec.limits
    t, q = result.traces["t"], result.traces["q"]
    n1 = spec.kinematics.dofs[0]
    fig, axes = plt.subplots(2, n1, figsize=(2.6 * n1, 5), sharex=True, layout="constrained")
    for arm in range(2):
        for j in range(n1):
            ax, k = axes[arm, j], arm * n1 + j
            ax.axhspan(q_lower[k], q_upper[k], color="tab:red", alpha=0.15)
            ax.plot(t, q[:, k], lw=1)
            ax.set_title(f"arm {arm + 1} joint {j + 1}", fontsize=9)
    fig.suptitle(f"{spec.name}: joint angles (rad) and their accessible ranges ({result.metrics['planner']})")
    fig.savefig(path, dpi=90)
    plt.close(fig)


def snapshot_figure(snapshots: dict, path: Path, title: str = ""):
    """Fig. 11 style: PyBullet frames at a few instants side by side, at most four a row (the targets drawn
    in ``TARGET_COLOURS``)."""
    times = sorted(snapshots)
    if not times:
        raise ValueError("snapshots must hold at least one frame, got none")
    cols = min(len(times), 4)
    rows = -(-len(times) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False,
                             layout="constrained")
    for ax in axes.flat:
        ax.axis("off")
    for ax, t in zip(axes.flat, times):
        ax.imshow(snapshots[t])
        ax.set_title(f"t = {t:g} s")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_animation(frames, path: Path, fps: float):
    """The frames as a video: MP4 (imageio's ffmpeg) or GIF, by the path's suffix."""
    import imageio.v2 as imageio

    path = Path(path)
    if path.suffix == ".mp4":
        imageio.mimwrite(path, list(frames), fps=fps, macro_block_size=8)
    elif path.suffix == ".gif":
        imageio.mimwrite(path, list(frames), duration=1000 / fps, loop=0)
    else:
        raise ValueError(f"animation path must end in .mp4 or .gif, got {path.name!r}")
