"""The SCANet weights that ship with the package, and their model card (docs/models/scanet.md,
"Shipped weights"): `legoeca-bench run scanet` without `-o checkpoint=…` uses them, with the
policy and threshold the card says were chosen on the val split."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from benchmark.errors import BenchError

WEIGHTS_DIR = Path(__file__).parent / "weights"
DEFAULT = "small-eca-mixed"


def card(name: str = DEFAULT) -> dict:
    """The model card (JSON) of shipped weights `name`."""
    path = WEIGHTS_DIR / f"{name}.json"
    if not path.is_file():
        raise BenchError(f"no shipped SCANet weights named {name!r} (in {WEIGHTS_DIR})")
    return json.loads(path.read_text())


def weights_path(name: str = DEFAULT) -> Path:
    """The checkpoint file of shipped weights `name`."""
    path = WEIGHTS_DIR / f"{name}.pt"
    if not path.is_file():
        raise BenchError(f"shipped SCANet weights {path} are missing from this install")
    return path


def resolve_options(options: dict) -> dict:
    """SCANet's options with the shipped weights filled in where no checkpoint is given: the
    checkpoint path and its sha256, and the card's policy and threshold unless given."""
    options = dict(options)
    if options.get("checkpoint"):
        return options
    info = card()
    path = weights_path()
    options["checkpoint"] = str(path)
    options["weights"] = f"shipped:{DEFAULT}"
    options["weights_sha256"] = hashlib.sha256(path.read_bytes()).hexdigest()
    options.setdefault("policy", info["policy"])
    if info.get("threshold") is not None:
        options.setdefault("threshold", info["threshold"])
    return options


def ship(checkpoint: Path, tune_json: Path, name: str, card_fields: dict) -> Path:
    """Write shipped weights `name` from a training run: the checkpoint without its optimiser
    state (weights, config, history, dataset, versions), and its card: `card_fields` (data
    command, seeds, training time, …) with the policy and threshold of the val sweep
    (`legoeca-bench train scanet tune`) and the val curves of the whole run (its last.pt's,
    when it is beside `checkpoint`). A `threshold` in `card_fields` replaces the sweep's only
    with a `threshold_chosen` saying how it was chosen (e.g. on chained val runs); the sweep's
    stays as `tune_threshold`."""
    if "threshold" in card_fields and not card_fields.get("threshold_chosen"):
        raise BenchError("a card threshold other than tune's needs a threshold_chosen")
    import torch

    from .checkpoint import load_checkpoint, save_checkpoint

    state = load_checkpoint(checkpoint)
    state.pop("optimizer", None)
    last = Path(checkpoint).with_name("last.pt")  # the whole run's curves, past the best epoch
    curves = load_checkpoint(last)["history"] if last.is_file() else state["history"]
    sweep = json.loads(Path(tune_json).read_text())
    WEIGHTS_DIR.mkdir(parents=True, exist_ok=True)
    out = WEIGHTS_DIR / f"{name}.pt"
    save_checkpoint(out, state)
    torch.load(out, weights_only=True)  # loads as the corrector will
    info = {
        "name": name,
        **card_fields,
        "config": state["config"],
        "epoch": state["epoch"] + 1,
        "dataset": state["dataset"],
        "versions": state["versions"],
        "val_curves": curves,
        "val_sweep": sweep["rows"],
        "policy": sweep["best"]["policy"],
        "threshold": card_fields.get("threshold", sweep["best"]["threshold"]),
        "tune_threshold": sweep["best"]["threshold"],
        "val_acc": sweep["best"]["val_acc"],
        "val_assembler_acc": sweep["assembler_acc"],
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
    }
    (WEIGHTS_DIR / f"{name}.json").write_text(json.dumps(info, indent=1) + "\n")
    (WEIGHTS_DIR / f"{name}.md").write_text(card_markdown(info))
    return out


def card_markdown(info: dict) -> str:
    """The model card as a page a person reads: how the weights were made, the val curves,
    and the policy chosen on val."""
    lines = [
        f"# SCANet weights `{info['name']}`",
        "",
        f"- data: `{info.get('data_command', '?')}` ({info.get('noise', '')})",
        f"- prepared: `{info.get('prepare_command', '?')}`",
        f"- trained: `{info.get('train_command', '?')}`, {len(info['val_curves'])} epochs in "
        f"{info.get('training_seconds', 0) / 60:.0f} min, the checkpoint of epoch "
        f"{info['epoch']} ({info.get('machine', '')})",
        f"- seeds: {info.get('seeds')}; examples: {info['dataset'].get('train_examples')} train, "
        f"{info['dataset'].get('val_examples')} val",
        f"- policy: `{info['policy']}`, threshold {info.get('tune_threshold', info['threshold'])}, "
        f"chosen with `{info.get('tune_command', 'tune')}` on "
        f"{info.get('chosen_on', 'the val split')}: {info['val_acc']:.4f} of val parts correct "
        f"against the assembler's {info['val_assembler_acc']:.4f}",
        # a threshold chosen after tune, on chained val runs, says so and how
        *([f"- threshold: {info['threshold_chosen']}"] if info.get("threshold_chosen") else []),
        f"- sha256 of the checkpoint: `{info['sha256']}`",
        "",
        "| epoch | train loss | val loss | status acc | status AUC | majority | seats policy | "
        "assembler |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in info["val_curves"]:
        lines.append(
            f"| {r['epoch']} | {r['train_loss']:.3f} | {r['val_loss']:.3f} | "
            f"{r['val_status_acc']:.3f} | {r.get('val_status_auc', float('nan')):.3f} | "
            f"{r['val_majority_acc']:.3f} | {r.get('val_seats_acc', float('nan')):.3f} | "
            f"{r['val_assembler_acc']:.3f} |"
        )
    lines += ["", "Val sweep (share of val parts left correct):", ""]
    lines += ["| policy | threshold | val acc |", "|---|---|---|"]
    lines += [
        f"| {r['policy']} | {r['threshold']} | {r['val_acc']:.4f} |" for r in info["val_sweep"]
    ]
    return "\n".join(lines) + "\n"
