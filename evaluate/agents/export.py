"""Each group's median run, saved small enough to commit: ``python -m evaluate agents ... --export-median DIR``.

Per env and agent group of rl_benchmark.json, the run whose evaluation return is the group's median (the
lower one of an even count) is written to ``DIR/{algo}/{run folder}/`` as a run folder that ``python -m
evaluate agents --runs DIR`` rolls out exactly as the original: its config.yml, command.txt, results.json
and VecNormalize statistics as they are, and a model.zip that keeps the weights the deterministic action is
computed from (the actor: PPO's policy network and action head, SAC's actor) and nothing else. The
critics, value heads and cost networks are zeroed and the optimizers' moments dropped, then the zip is
deflated, so what is left of them compresses to almost nothing.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

#: the policy's parameters the deterministic action reads (prefixes of its state_dict's names)
ACTOR = ("actor.", "mlp_extractor.policy_net.", "action_net.", "log_std", "features_extractor.",
         "pi_features_extractor.")
COPIED = ("config.yml", "command.txt", "results.json", "vecnormalize.pkl")


def median_runs(data: dict) -> list[dict]:
    """The run record of each (env, agent group) of ``data`` whose evaluation return is the group's median
    (the lower middle one of an even count; ties by seed)."""
    groups: dict[tuple, list] = {}
    for record in data.get("runs", []):
        if record.get("eval_returns"):
            groups.setdefault((record["env"], record["group"]), []).append(record)
    chosen = []
    for key in sorted(groups):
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


def export_median_runs(data: dict, out: Path) -> list[Path]:
    """Each group's median run (``median_runs``) as a small run folder under ``out``; the folders written."""
    from train.run_folder import RunFolder

    written = []
    for record in median_runs(data):
        folder = RunFolder(Path(record["run"]))
        if not folder.model.is_file():
            raise ValueError(f"run {record['run']} of {record['env']} / {record['group']} has no model.zip here: "
                             "export from the machine that holds the runs")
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
