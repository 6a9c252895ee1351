"""Each group's median run, saved small enough to commit: ``python -m evaluate agents ... --export-median DIR``.

Per env and agent group of rl_benchmark.json, the run whose evaluation return is the group's median (the
lower one of an even count) is written to ``DIR/{algo}/{run folder}/`` as a run folder that ``python -m
evaluate agents --runs DIR`` rolls out exactly as the original: its config.yml, command.txt, results.json
and VecNormalize statistics as they are, and a model.zip that keeps the weights the deterministic action is
computed from (the actor: PPO's policy network and action head, SAC's actor) and nothing else. The
critics, value heads and cost networks are zeroed and the optimizers' moments dropped, then the zip is
deflated, so what is left of them compresses to almost nothing.

A median run whose folder is gone (a grid trained in parts on machines whose run folders did not last) is
trained again from its record's command with ``retrain_dir`` (``--retrain-missing LOG_DIR``), and kept only
if it scores what its record holds on every evaluation task: the same run, made again for its weights.
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

#: the policy's parameters the deterministic action reads (prefixes of its state_dict's names)
ACTOR = ("actor.", "mlp_extractor.policy_net.", "action_net.", "log_std", "features_extractor.",
         "pi_features_extractor.")
COPIED = ("config.yml", "command.txt", "results.json", "vecnormalize.pkl")


def median_runs(data: dict, min_runs: int = 1) -> list[dict]:
    """The run record of each (env, agent group) of ``data`` with at least ``min_runs`` evaluated runs whose
    evaluation return is the group's median (the lower middle one of an even count; ties by seed)."""
    groups: dict[tuple, list] = {}
    for record in data.get("runs", []):
        if record.get("eval_returns"):
            groups.setdefault((record["env"], record["group"]), []).append(record)
    chosen = []
    for key in sorted(groups):
        if len(groups[key]) < min_runs:
            continue
        members = sorted(groups[key], key=lambda r: (r["eval_return"], r["seed"]))
        chosen.append(members[(len(members) - 1) // 2])
    return chosen


def slim_model(source: Path, target: Path, algo: str, constraint: str = "none"):
    """``source`` (an SB3 model.zip of this method) saved at ``target`` with only the actor's weights
    (module docstring), deflated."""
    import torch

    from train.methods import algo_class

    model = algo_class(algo, constraint).load(source, device="cpu")
    modules, _ = model._get_torch_save_params()
    with torch.no_grad():
        for name in modules:
            part = _attribute(model, name)
            if isinstance(part, torch.optim.Optimizer):
                part.state.clear()
            elif isinstance(part, torch.nn.Module):
                keep = ACTOR if name == "policy" else ()
                for key, tensor in part.state_dict(keep_vars=True).items():
                    if not key.startswith(keep):
                        tensor.zero_()
    target.parent.mkdir(parents=True, exist_ok=True)
    stored = target.with_suffix(".stored.zip")
    model.save(stored)
    with zipfile.ZipFile(stored) as plain, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as small:
        for item in plain.infolist():
            small.writestr(item.filename, plain.read(item.filename))
    stored.unlink()


def _attribute(model, dotted: str):
    for part in dotted.split("."):
        model = getattr(model, part)
    return model


def retrain_command(command: str, seed: int, log_dir: Path) -> list[str]:
    """A run record's ``python -m train`` command (SEED for its seed) as this interpreter's argv, training
    ``seed`` into ``log_dir``."""
    words = shlex.split(command)
    if words[:3] != ["python", "-m", "train"]:
        raise ValueError(f"not a python -m train command: {command!r}")
    words = [str(seed) if w == "SEED" else w for w in words[3:]]
    if "--log-dir" in words:
        words[words.index("--log-dir") + 1] = str(log_dir)
    else:
        words += ["--log-dir", str(log_dir)]
    return [sys.executable, "-m", "train", *words]


def retrained(record: dict, log_dir: Path, seeds) -> Path:
    """The run of ``record`` trained again from its command into ``log_dir``; a ValueError unless it gives the
    record's returns on the evaluation ``seeds`` (to 1e-9 on every task)."""
    from evaluate.agents.rollouts import env_of
    from evaluate.agents.run_data import evaluate_run, find_runs

    env_id, on = env_of(record["env"])
    argv = retrain_command(record["command"], int(record["seed"]), Path(log_dir))
    print(f"training {record['env']} / {record['group']} seed {record['seed']} again: {shlex.join(argv[1:])}", flush=True)
    done = subprocess.run(argv, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ValueError(f"training {record['group']} seed {record['seed']} again failed: {done.stderr[-2000:]}")
    runs = [r for r in find_runs(log_dir) if (r.config.env, r.method.label, r.config.seed)
            == (env_id, record["group"], record["seed"])]
    if len(runs) != 1:
        raise ValueError(f"{log_dir} holds {len(runs)} runs of {env_id} / {record['group']} seed {record['seed']}")
    got = np.array([e["return"] for e in evaluate_run(runs[0], seeds, fresh=True, on=on)])
    want = np.array(record["eval_returns"], dtype=float)
    if got.shape != want.shape or not np.allclose(got, want, rtol=0.0, atol=1e-9):
        worst = float(np.max(np.abs(got - want))) if got.shape == want.shape else float("nan")
        raise ValueError(f"{record['group']} seed {record['seed']} trained again is not the recorded run: its returns "
                         f"differ by up to {worst:.3g} on the evaluation tasks (trained at "
                         f"{record.get('trained_at', {}).get('commit', 'an unrecorded commit')}: train at that commit)")
    return runs[0].path


def export_median_runs(data: dict, out: Path, retrain_dir: Path | None = None, min_runs: int = 1) -> list[Path]:
    """Each group's median run (``median_runs``, of the groups with at least ``min_runs`` runs) as a small run
    folder under ``out``; the folders written. A median run without its model.zip here is trained again into
    ``retrain_dir`` (``retrained``), if given."""
    from evaluate.agents.rl_benchmark import settings_of
    from train.run_folder import RunFolder

    written = []
    for record in median_runs(data, min_runs):
        folder = RunFolder(Path(record["run"]))
        if not folder.model.is_file() and retrain_dir is not None:
            seeds = settings_of(data, record["env"])["evaluation_seeds"]
            folder = RunFolder(retrained(record, Path(retrain_dir), seeds))
        if not folder.model.is_file():
            raise ValueError(f"run {record['run']} of {record['env']} / {record['group']} has no model.zip here: "
                             "export from the machine that holds the runs, or train it again (--retrain-missing)")
        method = record["method"]
        target = Path(out) / method["algo"] / folder.path.name
        if target.exists():
            shutil.rmtree(target)
        target.mkdir(parents=True)
        for name in COPIED:
            if (folder.path / name).is_file():
                shutil.copy2(folder.path / name, target / name)
        slim_model(folder.model, target / "model.zip", method["algo"], method.get("constraint", "none"))
        written.append(target)
    return written
