"""Argument checks with errors that name the argument and what it allows (never a numpy TypeError)."""

from __future__ import annotations

import math
import numbers
import tempfile
from pathlib import Path


def choice(name: str, value, allowed):
    if not isinstance(value, str) and value is not None or value not in tuple(allowed):
        raise ValueError(f"{name} must be one of {tuple(allowed)}, got {value!r}")
    return value


def real(name: str, value, low: float | None = None, high: float | None = None, low_open: bool = True,
         what: str | None = None) -> float:
    """A finite real number (bool refused) in [low, high] (``low_open``: low excluded)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        raise ValueError(f"{name} must be {what or _range(low, high, low_open)}, got {value!r}")
    return value


def integer(name: str, value, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be a positive int in [{low}, {high}], got {value!r}")
    return int(value)


def boolean(name: str, value) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")
    return value


def _range(low, high, low_open):
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low:g}, {high:g}]"
    if low is not None:
        return f"{'>' if low_open else '>='} {low:g}"
    return f"<= {high:g}" if high is not None else "finite"


def writable_folder(path) -> str | None:
    """None if ``path`` is (or can be made) a folder we can write into, else what is wrong with it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"{path} exists and is not a folder"
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as error:
        return f"{path} is not writable ({error.strerror or error})"
    return None
