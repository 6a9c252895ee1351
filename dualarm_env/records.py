"""Committed result files: on what machine and commit they were measured, and the tables made
from them, written between marker lines."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run_git(*args) -> str | None:
    try:
        out = subprocess.run(["git", *args], check=False, cwd=REPO, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def _git(*args) -> str | None:
    """git's output in this library's own checkout, None elsewhere: an installed wheel (in site-packages,
    perhaps inside another repository's venv) has no commit of its own."""
    top = _run_git("rev-parse", "--show-toplevel")
    if top is None or Path(top.strip()).resolve() != REPO:
        return None
    return _run_git(*args)


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else ``platform.processor()``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> float | None:
    """The 1-minute load average (how many processes were running or waiting), None where unknown."""
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


PACKAGES = ("dualarm", "numpy", "numba", "pybullet", "mujoco", "gymnasium", "stable-baselines3", "torch", "qpsolvers", "daqp",
            "optuna", "rliable")


def versions() -> dict:
    """The installed version of each package the results depend on (None: not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    found = {}
    for name in PACKAGES:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = None
    return found


def provenance(note: str | None = None) -> dict:
    """Where and when a measurement was made: CPU model, core count, Python, date, git commit (and the
    tracked files the working tree had changed from it), the load average at the start, the packages'
    versions and a free-text ``note``."""
    status = _git("status", "--porcelain", "--untracked-files=no")
    changed = None if status is None else sorted(line[3:] for line in status.splitlines() if line.strip())
    commit = _git("rev-parse", "HEAD")
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "python": platform.python_version(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "commit": commit and commit.strip(), "uncommitted_changes": changed,
            "load_average_start": load_average(), "versions": versions(), "note": note}


def machine_line(record: dict) -> str:
    """One sentence naming the machine, date, commit and load of a ``provenance`` record (for a table's caption)."""
    commit = (record.get("commit") or "unknown")[:10]
    load = [record.get("load_average_start"), record.get("load_average_end")]
    load = " -> ".join(f"{x:.2f}" for x in load if x is not None)
    parts = [f"{record.get('cpu')}, {record.get('cores')} cores", f"{str(record.get('date'))[:10]}",
             f"commit {commit}" + (" with uncommitted changes" if record.get("uncommitted_changes") else ""),
             *([f"load average {load}"] if load else []), *([record["note"]] if record.get("note") else [])]
    return "; ".join(parts)


def read_block(text: str, begin: str, end: str) -> list[str] | None:
    """The lines between the line ``begin`` and the next line ``end`` (None if ``begin`` is not a line)."""
    lines = text.split("\n")
    if begin not in lines:
        return None
    start = lines.index(begin) + 1
    if end not in lines[start:]:
        raise ValueError(f"{begin!r} has no {end!r} after it")
    return lines[start:lines.index(end, start)]


def write_blocks(path, blocks: dict[tuple[str, str], list[str]]) -> list[str]:
    """In the markdown file at ``path``, replace the lines between each ``(begin, end)`` marker pair (the
    line ``begin`` and the next line ``end``) by its lines; the text around them stays as it was. Returns
    the begin markers found (a pair not in the file is skipped); a begin without its end is an error,
    raised before anything is written."""
    path = Path(path)
    lines, done = path.read_text().split("\n"), []
    for (begin, end), block in blocks.items():
        if begin not in lines:
            continue
        start = lines.index(begin) + 1
        if end not in lines[start:]:
            raise ValueError(f"{path}: {begin!r} has no {end!r} after it")
        lines[start:lines.index(end, start)] = list(block)
        done.append(begin)
    path.write_text("\n".join(lines))
    return done
