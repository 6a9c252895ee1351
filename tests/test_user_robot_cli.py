"""A user's robot through every entry point: ``--import MODULE`` on python -m train, train sweep and
evaluate, train.run after a late registration, subprocess env workers, bad module names, and the
``dualarm.robots`` entry-point group (dualarm_env/plugins.py)."""

import importlib.metadata
import json
import os
import shlex
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import pytest
import yaml

from dualarm_env import ENV_IDS, ROBOTS, TRACK_IDS
from dualarm_env.plugins import ENTRY_POINT_GROUP, import_robot_modules, load_entry_points
from dualarm_env.robots.registry import ENV_ROBOTS

pytest.importorskip("stable_baselines3")

REPO = Path(__file__).resolve().parents[1]
IIWA = ["--import", "examples.dual_iiwa"]
TINY_RUN = ["--timesteps", "256", "--n-envs", "1", "-p", "n_steps=128", "-p", "batch_size=64", "--eval-freq", "256",
            "--eval-episodes", "1", "--checkpoint-freq", "128", "--no-progress-bar"]

# a user's robot module, self-contained: tests/test_third_robot.py's two 2-link planar arms, registered on import
TINY_MODULE = textwrap.dedent('''
    from pathlib import Path

    from dualarm_env import RobotSpec, Scenario, register_robot
    from dualarm_env.kinematics import KeyPoint
    from dualarm_env.references import DualReference, ellipse, fixed_point

    L1, L2 = 0.3, 0.25
    MASS = '<inertial><mass value="0.001"/><inertia ixx="1e-7" iyy="1e-7" izz="1e-7" ixy="0" ixz="0" iyz="0"/></inertial>'


    def link(name, length):
        inertia = (f'<inertial><origin xyz="{length / 2} 0 0"/><mass value="0.5"/><inertia ixx="1e-4" iyy="1e-3" '
                   'izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>')
        shape = (f'<origin xyz="{length / 2} 0 0" rpy="0 1.5707963 0"/><geometry><capsule radius="0.02" '
                 f'length="{length}"/></geometry>')
        return f'<link name="{name}">{inertia}<visual>{shape}</visual><collision>{shape}</collision></link>'


    parts = ['<?xml version="1.0"?><robot name="tiny">', f'<link name="world">{MASS}</link>']
    for arm, x, yaw in (("a", -0.35, 0.0), ("b", 0.35, 3.14159265)):
        parts += [f'<link name="{arm}_base">{MASS}</link>',
                  f'<joint name="{arm}_mount" type="fixed"><parent link="world"/><child link="{arm}_base"/>'
                  f'<origin xyz="{x} 0 0.5" rpy="0 0 {yaw}"/></joint>',
                  link(f"{arm}_l1", L1), link(f"{arm}_l2", L2), f'<link name="{arm}_ee">{MASS}</link>']
        for j, (parent, child, offset) in enumerate(((f"{arm}_base", f"{arm}_l1", 0.0), (f"{arm}_l1", f"{arm}_l2", L1))):
            parts.append(f'<joint name="{arm}_j{j + 1}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                         f'<origin xyz="{offset} 0 0"/><axis xyz="0 -1 0"/>'
                         '<limit lower="-2.5" upper="2.5" velocity="2.0" effort="20"/></joint>')
        parts.append(f'<joint name="{arm}_tip" type="fixed"><parent link="{arm}_l2"/><child link="{arm}_ee"/>'
                     f'<origin xyz="{L2} 0 0"/></joint>')
    URDF = Path(__file__).with_name("__NAME__.urdf")
    URDF.write_text("".join(parts) + "</robot>")


    def key_points(arm):
        return (KeyPoint(f"{arm}_l1", (L1 / 2, 0, 0)), KeyPoint(f"{arm}_l2"), KeyPoint(f"{arm}_l2", (L2 / 2, 0, 0)),
                KeyPoint(f"{arm}_ee"))


    Q0 = (0.6, -0.9, -0.6, 0.9)
    SPEC = RobotSpec(
        name="__NAME__", urdf=URDF, arm_joints=(("a_j1", "a_j2"), ("b_j1", "b_j2")), ee_links=("a_ee", "b_ee"),
        key_points=(key_points("a"), key_points("b")), envelope_radius=0.03, safety_distance=0.08,
        task_axes=(0, 2), q_lower=(-2.5,) * 4, q_upper=(2.5,) * 4, qdot_max=(2.0,) * 4,
        scenarios={"reach": Scenario(Q0, lambda ee0: DualReference((ellipse(ee0[0] - (0.05, 0), (0.05, 0), (0, 0.05), 1.0),
                                                                   fixed_point(ee0[1]))), 3.0, "arm a circles")},
        nominal_q=Q0, random_spread=0.2, workspace=((-1, -0.1, -0.2), (1, 0.1, 1.2)),
        camera={"target": (0, 0, 0.5), "distance": 1.4, "yaw": 0.0, "pitch": -5.0})
    register_robot(SPEC, env_id="__ENV_ID__", overwrite=True)
''')


BUILT_IN = {"modular", "baxter"}
USER_MODULES = {"examples", "late_tiny", "my_robot", "plugin_tiny", "plugin_raising", "broken_robot"}


def write_robot_module(folder: Path, module: str, robot: str, env_id: str) -> Path:
    path = folder / f"{module}.py"
    path.write_text(TINY_MODULE.replace("__NAME__", robot).replace("__ENV_ID__", env_id))
    return path


@pytest.fixture
def forget():
    """Each test starts with the built-in robots only (a user robot other test modules registered is set
    aside), and whatever it registers or imports is unregistered and forgotten afterwards."""
    robots, env_robots, modules, path = dict(ROBOTS), dict(ENV_ROBOTS), dict(sys.modules), list(sys.path)
    specs = {env_id: gym.registry[env_id] for env_id in env_robots if env_id in gym.registry}
    for env_id, name in env_robots.items():
        if name not in BUILT_IN:
            ENV_ROBOTS.pop(env_id)
            gym.registry.pop(env_id, None)
    for name in set(robots) - BUILT_IN:
        ROBOTS.pop(name)
    for name in [name for name in sys.modules if name.split(".")[0] in USER_MODULES]:
        sys.modules.pop(name)
    yield
    for env_id in set(ENV_ROBOTS) | set(env_robots):
        gym.registry.pop(env_id, None)
    gym.registry.update(specs)
    ROBOTS.clear()
    ROBOTS.update(robots)
    ENV_ROBOTS.clear()
    ENV_ROBOTS.update(env_robots)
    for name in set(sys.modules) - set(modules):  # the robot modules only (not the libraries they first imported)
        if name.split(".")[0] in USER_MODULES:
            sys.modules.pop(name, None)
    sys.modules.update({name: module for name, module in modules.items() if name.split(".")[0] in USER_MODULES})
    sys.path[:] = path


def _python(*args, cwd=REPO, timeout=180, env=None):
    return subprocess.run([sys.executable, *args], check=False, cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=env)


# ------------------------------------------------------------------------------------------------------
# (a) python -m train --import examples.dual_iiwa: a shielded run, its record, its rerun and resumption
@pytest.fixture(scope="module")
def iiwa_runs(tmp_path_factory):
    """A 256-step shielded PPO run of the dual iiwa through the CLI, from the repo root: the runs' root."""
    root = tmp_path_factory.mktemp("iiwa_runs")
    out = _python("-m", "train", *IIWA, "--env", "dualarm/DualIiwa-v0", "--shield", "rnn", *TINY_RUN,
                  "--log-dir", str(root))
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    return root


def test_train_cli_trains_a_robot_of_your_own_and_records_the_import(iiwa_runs):
    folder = iiwa_runs / "ppo" / "DualIiwa-v0_rnn_s0"
    written = {p.name for p in folder.iterdir()}
    assert {"config.yml", "command.txt", "results.json", "model.zip", "evaluations.npz"} <= written
    assert json.loads((folder / "results.json").read_text())["timesteps"] == 256
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert config["imports"] == ["examples.dual_iiwa"] and config["env"] == "dualarm/DualIiwa-v0"
    command = (folder / "command.txt").read_text().splitlines()
    assert "--import examples.dual_iiwa" in command[0]
    # the recorded command reruns as it stands (here: resumed to a larger budget)
    again = _python(*shlex.split(command[0])[1:], "--resume", "--timesteps", "384")
    assert again.returncode == 0, again.stderr[-3000:]
    # and resuming needs no --import: the run's config.yml holds it
    resumed = _python("-m", "train", "--env", "dualarm/DualIiwa-v0", "--shield", "rnn", *TINY_RUN, "--log-dir",
                      str(iiwa_runs), "--resume", "--timesteps", "512")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert '"timesteps": 512' in resumed.stdout
    assert yaml.safe_load((folder / "config.yml").read_text())["imports"] == ["examples.dual_iiwa"]


def test_evaluate_agents_evaluates_a_run_of_your_own_robot_from_its_recorded_imports(iiwa_runs, tmp_path):
    """A fresh process with no --import: the run's config.yml names the module that registers its env."""
    out = _python("-m", "evaluate", "agents", "--runs", str(iiwa_runs), "--out", str(tmp_path), "--episodes", "1",
                  "--planners")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "DualIiwa-v0" in (tmp_path / "agents.md").read_text()


# (b) train.run in the same process, the robot registered after train was imported
def test_run_sees_a_robot_registered_after_train_was_imported(tmp_path, monkeypatch, forget):
    from train import resolve_config, run  # first: its registry reads must not be snapshots of this moment

    with pytest.raises(ValueError, match=r"env must be one of \[.*\], got 'dualarm/LateTiny-v0'"):
        resolve_config({"env": "dualarm/LateTiny-v0"})
    write_robot_module(tmp_path, "late_tiny", "late_tiny", "dualarm/LateTiny-v0")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module("late_tiny")
    config = {"env": "dualarm/LateTiny-v0", "n_envs": 1, "timesteps": 128, "eval_freq": 0, "eval_episodes": 1,
              "hyperparams": {"n_steps": 64, "batch_size": 64}, "checkpoint_freq": 128, "progress_bar": False,
              "log_dir": str(tmp_path / "runs")}
    results = run(config)
    assert results["env"] == "dualarm/LateTiny-v0" and results["timesteps"] == 128


def test_config_imports_are_imported_from_the_current_folder_and_recorded(tmp_path, monkeypatch, forget):
    """``imports`` in a train.run config: a my_robot.py in the current folder, not on sys.path."""
    from train.config import command_of
    from train.core import resolve_config

    write_robot_module(tmp_path, "my_robot", "my_tiny", "dualarm/MyTiny-v0")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    cfg = resolve_config({"imports": ["my_robot"], "env": "dualarm/MyTiny-v0", "log_dir": str(tmp_path)})
    assert "my_tiny" in ROBOTS and cfg["imports"] == ["my_robot"]
    assert command_of(cfg).startswith("python -m train --import my_robot --env dualarm/MyTiny-v0 ")


def test_recorded_command_with_imports_parses_back_to_the_same_config(tmp_path, forget):
    from train.__main__ import parse_args
    from train.config import command_of
    from train.core import resolve_config

    cfg = resolve_config({"imports": ["examples.dual_iiwa", "json"], "env": "dualarm/DualIiwa-v0", "shield": "rnn",
                          "log_dir": str(tmp_path)})
    args = parse_args(shlex.split(command_of(cfg))[3:])
    assert args.imports == ["examples.dual_iiwa", "json"]
    again = resolve_config({**vars(args), "hyperparams": dict(args.hyperparams), "env_kwargs": dict(args.env_kwargs),
                            "progress_bar": cfg["progress_bar"]})
    assert again == cfg


def test_subprocess_env_workers_import_the_modules_first(forget):
    """An AsyncVectorEnv worker is a fresh process: a run's env function (``EnvFactory``, what its vec env
    is made of) imports the run's modules before gym.make."""
    from gymnasium.vector import AsyncVectorEnv

    from train.core import EnvFactory
    from train.resolved import resolve

    cfg = resolve({"imports": ["examples.dual_iiwa"], "env": "dualarm/DualIiwa-v0", "shield": "rnn",
                   "vec_env": "dummy"})
    venv = AsyncVectorEnv([EnvFactory(cfg.imports, cfg.env, {"shield": cfg.shield, **cfg.env_kwargs})],
                          context="spawn")
    try:
        obs, _ = venv.reset(seed=0)
        assert obs.shape[0] == 1
        assert venv.get_attr("spec")[0].id == "dualarm/DualIiwa-v0"
    finally:
        venv.close()


# (c) python -m evaluate --import examples.dual_iiwa --robot dual_iiwa, on a short run
def test_evaluate_cli_runs_a_robot_of_your_own(tmp_path):
    out = _python("-m", "evaluate", *IIWA, "--robot", "dual_iiwa", "--scenario", "circle", "--planner", "rnn",
                  "--duration", "0.2", "--out", str(tmp_path), "--no-figures")
    assert out.returncode == 0, out.stderr[-3000:]
    assert '"robot": "dual_iiwa"' in out.stdout and (tmp_path / "metrics.json").is_file()


def test_evaluate_cli_checks_names_against_the_live_registry(capsys, forget):
    from evaluate.__main__ import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--robot", "dual_iiwa", "--scenario", "circle", "--planner", "rnn"])
    assert exit_info.value.code == 2
    assert "--robot must be one of ['modular', 'baxter'" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # imported: the robot is known, its scenario is checked
        main([*IIWA, "--robot", "dual_iiwa", "--scenario", "nope", "--planner", "rnn"])
    assert "--scenario must be one of ('circle',) for --robot dual_iiwa" in capsys.readouterr().err


# (d) python -m train sweep --import: every trial, a fresh process, gets the imports
def test_sweep_trials_carry_the_imports(tmp_path, forget):
    from train.sweep import load_spec, trials

    spec = tmp_path / "sweep.yml"
    spec.write_text(textwrap.dedent(f"""
        log_dir: {tmp_path / 'runs'}
        envs: [dualarm/DualIiwa-v0]
        seeds: [0, 1]
        imports: [examples.dual_iiwa]
        methods:
          - {{algo: ppo}}
          - {{algo: ppo, shield: rnn, imports: [json]}}
        """))
    loaded = load_spec(spec)
    loaded["imports"] = ["collections", *loaded["imports"]]  # what --import collections adds
    configs = trials(loaded)
    assert [c["imports"] for c in configs] == [["collections", "examples.dual_iiwa"]] * 2 + \
        [["collections", "examples.dual_iiwa", "json"]] * 2


@pytest.mark.xdist_group("ray")  # one local Ray instance at a time (they share a temp dir)
# Ray in the slow set (86 s): a trial imports its config's modules whichever backend runs it, and Ray running
# trial configs is in the default set (tests/test_sweep.py)
@pytest.mark.parametrize("backend", ["local", pytest.param("ray", marks=pytest.mark.slow)])
def test_sweep_cli_passes_the_imports_to_its_workers(backend, tmp_path):
    """Each trial runs in a fresh process (a spawned pool worker, a Ray worker) that imports the modules."""
    if backend == "ray":
        pytest.importorskip("ray")
    spec = tmp_path / "sweep.yml"
    spec.write_text(textwrap.dedent(f"""
        log_dir: {tmp_path / 'runs'}
        envs: [dualarm/DualIiwa-v0]
        seeds: [0]
        methods:
          - {{algo: ppo, n_envs: 1, hyperparams: {{n_steps: 64, batch_size: 64}}}}
        budgets: {{ppo: 128}}
        overrides: {{eval_freq: 0, eval_episodes: 1, checkpoint_freq: 128}}
        """))
    out = _python("-m", "train", "sweep", str(spec), *IIWA, "--workers", "1", "--backend", backend)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert "trained" in out.stdout
    folder = tmp_path / "runs" / "ppo" / "DualIiwa-v0_none_s0"
    assert yaml.safe_load((folder / "config.yml").read_text())["imports"] == ["examples.dual_iiwa"]
    assert (folder / "command.txt").read_text().startswith("python -m train --import examples.dual_iiwa --env ")


def test_benchmarks_measure_a_robot_of_your_own():
    """A benchmark runs as a script (sys.path[0] is benchmarks/): --import finds the module from the repo root."""
    out = _python("benchmarks/env_speed.py", *IIWA, "--envs", "dualarm/DualIiwa-v0", "--steps", "20", "--resets", "1",
                  "--loads", "1")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| dualarm/DualIiwa-v0 | kinematic |" in out.stdout and "dualarm/Modular-v0" not in out.stdout
    bad = _python("benchmarks/shield_speed.py", "--envs", "dualarm/DualIiwa-v0")
    assert bad.returncode == 2 and f"--envs must be among {list(ENV_IDS + TRACK_IDS)}" in bad.stderr  # built-in ids


# (e) a module that cannot be imported: a clear error naming it, before any work
@pytest.mark.parametrize("name, match", [
    ("no_such_robot_module", r"import 'no_such_robot_module' failed: ModuleNotFoundError"),
    ("examples/dual_iiwa.py", r"'examples/dual_iiwa.py' is not a module name \(a module name, not a file: 'examples.dual_iiwa'"),
])
def test_a_bad_module_is_a_one_line_error_naming_it(name, match, tmp_path, capsys):
    import re

    from evaluate.__main__ import main as evaluate_main
    from train.__main__ import main as train_main
    from train.sweep import main as sweep_main

    assert train_main(["--import", name, "--log-dir", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("python -m train: error: ") and re.search(match, err), err
    assert not (tmp_path / "runs").exists()
    spec = tmp_path / "sweep.yml"
    spec.write_text(f"log_dir: {tmp_path / 'runs'}\nenvs: [dualarm/Modular-v0]\nseeds: [0]\nmethods: [{{algo: ppo}}]\n")
    assert sweep_main([str(spec), "--import", name]) == 2
    assert re.search(match, capsys.readouterr().err)
    with pytest.raises(SystemExit) as exit_info:
        evaluate_main(["--import", name])
    assert exit_info.value.code == 2 and re.search(match, capsys.readouterr().err)


def test_a_module_that_fails_while_registering_is_named(tmp_path, monkeypatch, forget):
    (tmp_path / "broken_robot.py").write_text("raise RuntimeError('no URDF here')\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"import 'broken_robot' failed: RuntimeError: no URDF here"):
        import_robot_modules(["broken_robot"])
    with pytest.raises(TypeError, match="imports must be a list"):
        import_robot_modules("examples.dual_iiwa")


# (f) the dualarm.robots entry-point group
def test_entry_points_are_loaded_and_a_broken_one_warns(tmp_path, monkeypatch, forget):
    write_robot_module(tmp_path, "plugin_tiny", "plugin_tiny", "dualarm/PluginTiny-v0")
    (tmp_path / "plugin_raising.py").write_text("raise ValueError('bad spec')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    points = [importlib.metadata.EntryPoint("broken", "no_such_plugin_module", ENTRY_POINT_GROUP),
              importlib.metadata.EntryPoint("tiny", "plugin_tiny", ENTRY_POINT_GROUP),
              importlib.metadata.EntryPoint("raising", "plugin_raising", ENTRY_POINT_GROUP),
              importlib.metadata.EntryPoint("other", "json", "some.other.group")]
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda group=None: [p for p in points if p.group == group])
    with pytest.warns(RuntimeWarning) as caught:
        assert load_entry_points() == ["tiny"]
    messages = [str(w.message) for w in caught]
    assert any("dualarm.robots plugin 'broken' (no_such_plugin_module) failed to load: ModuleNotFoundError" in m
               for m in messages), messages
    assert any("plugin 'raising' (plugin_raising) failed to load: ValueError: bad spec" in m for m in messages)
    assert ROBOTS["plugin_tiny"] and "dualarm/PluginTiny-v0" in gym.registry


def test_an_installed_plugin_registers_its_robot_at_import_dualarm_env(tmp_path):
    """A package with a dist-info declaring the group (as pip install writes it), in a fresh interpreter:
    ``import dualarm_env`` alone registers its robot, and a broken plugin beside it only warns."""
    site = tmp_path / "site"
    (site / "my_pkg").mkdir(parents=True)
    (site / "my_pkg" / "__init__.py").write_text("")
    write_robot_module(site / "my_pkg", "robots", "pkg_tiny", "dualarm/PkgTiny-v0")
    info = site / "my_pkg-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: my_pkg\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nmy_robot = my_pkg.robots\nbroken = my_pkg.nope\n")
    code = ("import warnings; warnings.simplefilter('always')\n"
            "import dualarm_env, gymnasium as gym\n"
            "print(dualarm_env.env_ids()); gym.make('dualarm/PkgTiny-v0', shield='rnn').reset(seed=0)\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = _python("-c", code, cwd=tmp_path, env=env, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "'dualarm/PkgTiny-v0'" in out.stdout
    assert "dualarm.robots plugin 'broken' (my_pkg.nope) failed to load: ModuleNotFoundError" in out.stderr
