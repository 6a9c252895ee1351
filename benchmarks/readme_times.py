"""The times the README's first lines state: each of its two commands' install, and its test suite.

    python benchmarks/readme_times.py [--what install suite] [--json [docs/results/readme_times.json]] [--note TEXT]

Works on a clean clone of this checkout's HEAD in a temporary folder, as a new user's (and CI's) clone: each
command of the README's first bash block is run up to its final ``python -m ...`` (the install: a fresh
``.venv``, pip's cache off), timed; then the test command's ``python -m pytest`` in that venv with a
fresh numba cache (``NUMBA_CACHE_DIR`` empty), timed, with pytest's counts. The install fetches from
wherever pip is configured to (recorded as ``pip_sources``: its index and find-links settings), so its time
depends on them; run the suite with nothing else running. The timed tree is the commit (HEAD), so a working
tree with uncommitted changes is refused.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from dualarm_env.records import load_average, provenance

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_JSON = ROOT / "docs" / "results" / "readme_times.json"
WHAT = ("install", "suite")
JOB = " && python -m "  # where a README command's install ends and its job begins


def readme_commands(readme: Path = ROOT / "README.md") -> dict[str, str]:
    """The README's two first commands, ``{"main": ..., "tests": ...}``: the first two non-comment lines of
    its first bash block, each an install followed by ``&& python -m <job>``."""
    block = re.search(r"```bash\n(.*?)```", readme.read_text(), re.DOTALL)
    lines = [] if block is None else [x for x in block.group(1).splitlines() if x.strip() and not x.startswith("#")]
    if len(lines) < 2 or not all(JOB in line for line in lines[:2]):
        raise ValueError(f"{readme}'s first bash block must start with two commands of the form "
                         f"'INSTALL{JOB}JOB', got {lines[:2]}")
    return dict(zip(("main", "tests"), lines[:2]))


def pytest_counts(output: str) -> dict[str, int]:
    """pytest's final summary as counts, e.g. ``{"passed": 1061, "xfailed": 8}`` (ValueError if absent)."""
    summary = [line for line in output.splitlines() if re.search(r"\d+ (passed|failed).* in [\d.]+s", line)]
    if not summary:
        raise ValueError(f"no pytest summary line in the output's last lines: {output.splitlines()[-5:]}")
    found = re.findall(r"(\d+) (passed|failed|skipped|deselected|xfailed|xpassed|errors?)", summary[-1])
    return {kind.replace("errors", "error"): int(n) for n, kind in found}


def pip_sources() -> dict[str, str]:
    """Where pip installs from here: its index, extra-index and find-links settings (``pip config list``
    and the ``PIP_*`` variables), so a time is read with the sources it was measured with."""
    listed = subprocess.run([sys.executable, "-m", "pip", "config", "list"], check=False, capture_output=True,
                            text=True).stdout
    keys = ("index-url", "extra-index-url", "find-links")
    found = {line.split("=", 1)[0].strip(): line.split("=", 1)[1].strip().strip("'")
             for line in listed.splitlines() if "=" in line and line.split("=", 1)[0].strip().endswith(keys)}
    found.update({name: value for name, value in os.environ.items()
                  if name in ("PIP_INDEX_URL", "PIP_EXTRA_INDEX_URL", "PIP_FIND_LINKS")})
    return found


def _clean_copy(folder: Path) -> Path:
    """A clean clone of this checkout at its HEAD in ``folder/repo``, as CI takes one (the tests read git's
    commit for their provenance records)."""
    repo = folder / "repo"
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    subprocess.run(["git", "clone", "--quiet", "--no-hardlinks", str(ROOT), str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "checkout", "--quiet", "--detach", head], check=True)
    return repo


def _timed(command: str, cwd: Path, env: dict) -> tuple[float, str]:
    start = time.perf_counter()
    done = subprocess.run(["bash", "-c", command], check=False, cwd=cwd, env=env, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode:
        raise RuntimeError(f"{command!r} failed ({done.returncode}):\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    return seconds, done.stdout


def measure(what=WHAT, progress=print) -> dict:
    """{"install": {"main": {"command", "seconds"}, "tests": ...}, "suite": {"command", "seconds", "counts"}}
    for the parts in ``what`` (the suite runs in the test command's install, made first; its time is kept
    only when ``what`` has "install")."""
    commands = readme_commands()
    results = {}
    env = {**os.environ, "PIP_NO_CACHE_DIR": "1"}
    env.pop("VIRTUAL_ENV", None)
    with tempfile.TemporaryDirectory() as folder:
        repo = _clean_copy(Path(folder))
        installs = ["main", "tests"] if "install" in what else ["tests"]
        for name in installs:
            shutil.rmtree(repo / ".venv", ignore_errors=True)
            install = commands[name].split(JOB)[0]
            progress(f"install ({name}): {install}")
            seconds, _ = _timed(install, repo, env)
            if "install" in what:
                results.setdefault("install", {})[name] = {"command": install, "seconds": round(seconds, 1)}
        if "suite" in what:
            job = "python -m " + commands["tests"].split(JOB, 1)[1]
            cache = Path(folder) / "numba_cache"
            cache.mkdir()
            progress(f"suite: {job}")
            start_load = load_average()
            seconds, output = _timed(f". .venv/bin/activate && {job}", repo, {**env, "NUMBA_CACHE_DIR": str(cache)})
            results["suite"] = {"command": job, "seconds": round(seconds, 1), "counts": pytest_counts(output),
                                "load_average_start": start_load, "load_average_end": load_average()}
    return results


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--what", nargs="+", choices=WHAT, default=list(WHAT), help="what to time (default: both)")
    parser.add_argument("--json", type=Path, nargs="?", const=DEFAULT_JSON, metavar="PATH",
                        help="also write the results, with the machine and commit, into PATH (default "
                             f"{DEFAULT_JSON.relative_to(ROOT)}; the parts not timed now are kept)")
    parser.add_argument("--note", help="with --json: a note stored with the machine, e.g. what else ran beside it")
    args = parser.parse_args(argv)
    if args.note is not None and args.json is None:
        parser.error("--note is stored in the --json file: add --json")
    machine = provenance(args.note)
    if machine["uncommitted_changes"]:
        parser.error(f"the timed tree is HEAD, but the working tree changes {machine['uncommitted_changes']}: commit first")
    machine["pip_sources"] = pip_sources()
    results = measure(args.what, progress=lambda line: print(line, file=sys.stderr))
    print(json.dumps(results, indent=1))
    if args.json is not None:
        data = json.loads(args.json.read_text()) if args.json.is_file() else {}
        for part, value in results.items():
            data[part] = {"machine": machine, **value}
        args.json.write_text(json.dumps(data, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
