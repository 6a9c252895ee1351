"""Fixtures shared by test modules."""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):  # before numba is imported: its threads spin, and the workers share the cores
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import shutil
from pathlib import Path

import pytest
from user_robots import import_dual_iiwa


@pytest.fixture(scope="module")
def dual_iiwa():
    """The env id of a robot the library did not write (examples/dual_iiwa.py), registered."""
    return import_dual_iiwa().ENV_ID


@pytest.fixture(scope="session")
def _trained_once(tmp_path_factory):
    from train_runs import train_runs

    return train_runs(tmp_path_factory.mktemp("trained"))


@pytest.fixture(scope="module")
def runs(_trained_once, tmp_path_factory):
    """The three tiny trainings of tests/train_runs.py (trained once per session), copied for each module,
    which may resume and evaluate them as it likes."""
    return Path(shutil.copytree(_trained_once, tmp_path_factory.mktemp("runs") / "runs"))
