"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import numpy as np

from dualarm_env.sim import silenced_output


def stats(seconds) -> dict:
    """Median and p95 of durations given in seconds, in microseconds."""
    us = np.asarray(seconds, dtype=float) * 1e6
    return {"median": float(np.median(us)), "p95": float(np.percentile(us, 95))}


quiet = silenced_output  # PyBullet's C-level banner and argv[0]= lines


def cell(stat: dict, width: int, digits: int = 0) -> str:
    """A "median / p95" table cell, right-aligned in ``width`` characters."""
    return f"{stat['median']:.{digits}f} /{stat['p95']:>5.0f}".rjust(width)
