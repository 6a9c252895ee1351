"""Helpers shared by the benchmark scripts."""

from __future__ import annotations

import contextlib
import os
import sys

import numpy as np


def stats(seconds) -> dict:
    """Median and p95 of durations given in seconds, in microseconds."""
    us = np.asarray(seconds, dtype=float) * 1e6
    return {"median": float(np.median(us)), "p95": float(np.percentile(us, 95))}


@contextlib.contextmanager
def quiet():
    """Silence what C code prints to the process's stdout (PyBullet's ``argv[0]=`` on connect)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    try:
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)



def cell(stat: dict, width: int, digits: int = 0) -> str:
    """A "median / p95" table cell, right-aligned in ``width`` characters."""
    return f"{stat['median']:.{digits}f} /{stat['p95']:>5.0f}".rjust(width)
