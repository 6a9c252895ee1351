"""benchmarks/readme_times.py: the README's two commands read from its first lines, pytest's summary read
into counts, and the README's stated times equal to the committed docs/results/readme_times.json."""

import importlib.util
import json
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("readme_times", REPO / "benchmarks" / "readme_times.py")
readme_times = importlib.util.module_from_spec(_spec)  # a benchmark script's module, not a package's
_spec.loader.exec_module(readme_times)


def test_the_readme_commands_are_read_from_its_first_block():
    commands = readme_times.readme_commands()
    assert commands["main"].endswith("&& python -m evaluate")
    assert commands["tests"].endswith("&& python -m pytest")
    for command in commands.values():
        assert command.startswith("python3 -m venv .venv && . .venv/bin/activate && pip install torch==2.13.0")


def test_ci_installs_exactly_as_the_readme_test_command_says():
    """.ci/run's first pip lines are the test command's installs (CI must install as a new user would)."""
    install = readme_times.readme_commands()["tests"].split(readme_times.JOB)[0]
    readme_pips = [part.strip() for part in install.split("&&") if part.strip().startswith("pip install")]
    ci_pips = [line.replace(" --quiet", "") for line in (REPO / ".ci" / "run").read_text().splitlines()
               if line.startswith("pip install")]
    assert ci_pips[:len(readme_pips)] == readme_pips


def test_a_readme_without_the_two_commands_is_refused(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\n```bash\npip install dualarm\n```\n")
    with pytest.raises(ValueError, match="two commands of the form"):
        readme_times.readme_commands(readme)


@pytest.mark.parametrize("line, counts", [
    ("1061 passed, 8 xfailed in 546.12s (0:09:06)", {"passed": 1061, "xfailed": 8}),
    ("==== 3 failed, 1058 passed, 2 skipped, 9 deselected in 601.00s (0:10:01) ====",
     {"failed": 3, "passed": 1058, "skipped": 2, "deselected": 9}),
])
def test_pytest_summary_lines_are_read_into_counts(line, counts):
    assert readme_times.pytest_counts(f"collected\n....\n{line}\n") == counts


def test_output_without_a_summary_is_refused():
    with pytest.raises(ValueError, match="no pytest summary"):
        readme_times.pytest_counts("ImportError while loading conftest\n")


def test_the_readme_states_the_committed_install_times():
    """README's "The install took A s for the first command and B s for the second" is what
    docs/results/readme_times.json holds for the README's two commands as they are now."""
    data = json.loads((REPO / "docs" / "results" / "readme_times.json").read_text())["install"]
    commands = readme_times.readme_commands()
    for name in ("main", "tests"):
        assert data[name]["command"] == commands[name].split(readme_times.JOB)[0], f"{name}: timed another command"
    stated = re.search(r"The install took (\d+) s for the first\s+command and (\d+) s for the second",
                       (REPO / "README.md").read_text())
    assert stated is not None, "README no longer states the install times"
    assert [int(x) for x in stated.groups()] == [round(data[n]["seconds"]) for n in ("main", "tests")]


def test_the_readme_states_the_committed_suite_time():
    """README's "N tests in S s (" is docs/results/readme_times.json's suite: every test it counted, its time."""
    suite = json.loads((REPO / "docs" / "results" / "readme_times.json").read_text())["suite"]
    stated = re.search(r"([\d,]+) tests in (\d+) s \(", (REPO / "README.md").read_text())
    assert stated is not None, "README no longer states the suite's time"
    assert int(stated.group(1).replace(",", "")) == sum(suite["counts"].values())
    assert int(stated.group(2)) == round(suite["seconds"])
    assert suite["command"] == "python -m " + readme_times.readme_commands()["tests"].split(readme_times.JOB, 1)[1]
