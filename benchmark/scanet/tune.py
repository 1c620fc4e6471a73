"""Choose SCANet's policy and threshold on the val split (docs/models/scanet.md, "Choosing the
policy"): the share of val parts each policy leaves at the correct pose, at each threshold on
both sides of 0.5, from one pass of the trained model, decided by the benchmark corrector's own
code (`engine.sweep`). The benchmark never informs this choice."""

from __future__ import annotations

import json
from pathlib import Path

from benchmark.errors import BenchError
from legoeca import atomic

from .cache import CachedExamples, prepare_cache
from .checkpoint import load_model, pick_device
from .engine import THRESHOLDS, Loop, sweep, val_parts
from .loss import status_weights


def tune(
    checkpoint: Path,
    data: Path,
    cache: Path | None = None,
    loop: Loop | None = None,
    thresholds: tuple[float | None, ...] = THRESHOLDS,
    progress: bool = True,
) -> dict:
    """Val accuracy of every (policy, threshold); the best pair, ties to the earlier listed
    (no threshold first); and the assembler's own share, for reference."""
    loop = loop or Loop(pick_device("auto"))
    model, state = load_model(checkpoint, loop.device)
    if state["dataset"]["manifest_sha256"] != _manifest_sha(data):
        raise BenchError(f"{checkpoint}: trained on another dataset than {data}")
    folder = prepare_cache(data, model.config, cache, progress=progress).folder
    counts = state["dataset"].get("status_counts")
    weight = status_weights(model.config, counts) if counts else None
    parts, loss = val_parts(model, CachedExamples(folder, "val"), model.config, loop, weight)
    rows, best = sweep(parts, thresholds)
    return {
        "checkpoint": str(checkpoint),
        "val_parts": len(parts),
        "val_loss": loss,
        "assembler_acc": sum(v.truth == 0 for v in parts) / max(len(parts), 1),
        "rows": rows,
        "best": best,
    }


def _manifest_sha(data: Path) -> str:
    from .train import manifest_sha256

    return manifest_sha256(data)


def write_tune(result: dict, path: Path) -> None:
    """The sweep as JSON, written atomically."""
    atomic.write_text(path, json.dumps(result, indent=1) + "\n")


def format_tune(result: dict) -> str:
    """The sweep as a table: one row per policy, one column per threshold."""
    thresholds = sorted({r["threshold"] for r in result["rows"]}, key=lambda t: (t is not None, t))
    head = ["policy"] + ["none" if t is None else f"{t:g}" for t in thresholds]
    lines = ["  ".join(f"{h:>12}" for h in head)]
    for policy in dict.fromkeys(r["policy"] for r in result["rows"]):
        acc = {r["threshold"]: r["val_acc"] for r in result["rows"] if r["policy"] == policy}
        lines.append("  ".join([f"{policy:>12}"] + [f"{acc[t]:12.4f}" for t in thresholds]))
    b = result["best"]
    lines.append(
        f"val parts {result['val_parts']}, assembler {result['assembler_acc']:.4f}; best: "
        f"{b['policy']} at threshold {b['threshold']} ({b['val_acc']:.4f})"
    )
    return "\n".join(lines)
