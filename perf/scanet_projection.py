"""SCANet at the paper's scale, projected from this machine: preparation CPU time and cache
bytes per example (measured on one dataset shard), and the training FLOPs of one example
(torch's FlopCounterMode on a real batch at reduced image sizes, extrapolated in pixels), then
one `paper` epoch on 120k examples: preparation CPU-hours, cache disk, and GPU time at a
stated sustained throughput (the GPU number is an estimate until perf/gpu_check.py runs).

    python perf/scanet_projection.py --data DIR [--config paper] [--tflops 200]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

EXAMPLES = 120_000


def prepare_cost(data: Path, config) -> dict:
    """Prepare the first shard of `data` for `config` in this process: CPU s and bytes per
    example."""
    from benchmark.scanet.cache import prepare_shard
    from legoeca.shards.manifest import read_manifest

    shard = sorted(read_manifest(data).shards, key=lambda s: s.index)[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / shard.file
        t0 = time.process_time()
        entry = prepare_shard(config.to_dict(), str(data / shard.file), shard.sha256, str(out))
        cpu = time.process_time() - t0
        n = sum(entry["examples"].values())
        return {
            "examples": n,
            "cpu_s_per_example": cpu / n,
            "bytes_per_example": out.stat().st_size / n,
        }


def first_items(data: Path, config, n: int = 2) -> list[dict]:
    """The first `n` train or val examples of `data` prepared for `config` (as the cache would)."""

    from benchmark.scanet.data import PartTable, prepare_from_manual
    from legoeca.parts import default_catalog
    from legoeca.shards import open_dataset

    table = PartTable(default_catalog(), config.part_pool)
    reader = open_dataset(data)
    manuals = {e.index: e.manual for e in reader.manual_entries()}
    items = []
    for ex in reader.examples():
        if ex.split == "test":
            continue
        items.append(prepare_from_manual(config, table, ex, manuals[ex.manual_index]))
        if len(items) == n:
            return items
    return items


def train_flops(data: Path, config, sizes: tuple[int, ...]) -> dict:
    """Forward + backward FLOPs of one example at each image size (a batch of the dataset's
    first examples), and the per-pixel fit used to extrapolate to `config.image_size`."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from benchmark.scanet.checkpoint import build_model
    from benchmark.scanet.data import collate
    from benchmark.scanet.loss import scanet_loss

    torch.manual_seed(0)
    out = {}
    for size in sizes:
        small = dataclasses.replace(config, image_size=size, crop_size=min(config.crop_size, size))
        batch = collate(first_items(data, small))
        model, _ = build_model(small)
        model.train()
        with FlopCounterMode(display=False) as counter:
            scanet_loss(model(batch), batch, small)["loss"].backward()
        out[size] = counter.get_total_flops() / len(batch["part_type"])
    a, b = sorted(sizes)[:2]
    per_pixel = (out[b] - out[a]) / (b * b - a * a)
    fixed = out[a] - per_pixel * a * a
    target = fixed + per_pixel * config.image_size**2
    return {"measured": out, "per_example_at_config": target}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a generated dataset (one shard used)")
    ap.add_argument("--config", default="paper")
    ap.add_argument("--sizes", default="64,128", help="image sizes the FLOPs are counted at")
    ap.add_argument("--tflops", type=float, default=200.0, help="assumed sustained TFLOP/s")
    ap.add_argument("--out", type=Path, default=None, help="write the numbers as JSON here")
    args = ap.parse_args(argv)

    from benchmark.scanet.config import load_config

    config = load_config(args.config)
    prep = prepare_cost(args.data, config)
    flops = train_flops(args.data, config, tuple(int(s) for s in args.sizes.split(",")))
    gpu_s = flops["per_example_at_config"] * EXAMPLES / (args.tflops * 1e12)
    report = {
        "config": args.config,
        "prepare": prep,
        "train_flops": flops,
        "epoch_120k": {
            "prepare_cpu_hours": prep["cpu_s_per_example"] * EXAMPLES / 3600,
            "cache_gib": prep["bytes_per_example"] * EXAMPLES / 2**30,
            "train_tflop": flops["per_example_at_config"] * EXAMPLES / 1e12,
            "gpu_minutes_at_assumed_tflops": gpu_s / 60,
            "assumed_tflops": args.tflops,
        },
    }
    text = json.dumps(report, indent=1, default=str)
    print(text)
    if args.out:
        args.out.write_text(text + "\n")
    return report


if __name__ == "__main__":
    main()
