"""Provenance records: the commit is this library's own, never that of a repository it is installed inside."""

import shutil
import subprocess

import pytest

from dualarm_env import records


def test_the_checkout_records_its_commit_and_the_library_version():
    if shutil.which("git") is None or records._run_git("rev-parse", "HEAD") is None:
        pytest.skip("not run from a git checkout")
    record = records.provenance()
    assert record["commit"] == records._run_git("rev-parse", "HEAD").strip() and len(record["commit"]) == 40
    assert record["versions"]["dualarm"]


def test_a_library_inside_another_repository_records_no_commit(tmp_path, monkeypatch):
    """A wheel installed into a venv inside some other git repository: that repository's commit is not ours."""
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=x", "-c", "user.email=x@x", "commit", "-q",
                    "--allow-empty", "-m", "other"], check=True)
    site = tmp_path / "venv" / "lib" / "site-packages"
    site.mkdir(parents=True)
    monkeypatch.setattr(records, "REPO", site)
    assert records._run_git("rev-parse", "HEAD") is not None  # git itself finds the other repository
    record = records.provenance()
    assert record["commit"] is None and record["uncommitted_changes"] is None
