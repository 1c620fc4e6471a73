"""Generation throughput on this machine (for `make perf`, not a test).

Generates N manuals at the default scale (512² images, default assembler) with 2 workers, then
re-renders exactly the images that dataset needs (step images, erroneous renders, part crops)
with the same parallelism. Prints examples/s, bytes per example (total and per stored column),
the time split per stage (summed over workers), and last the ratio whole run / renders alone.
Both are timed `PERF_ROUNDS` times (default 2), alternating, and the ratio is of the fastest of
each: on a shared machine one round of either can come out 30 % slow.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import h5py
from joblib import Parallel, delayed

from legoeca.assembly import Placement
from legoeca.generate import GenerateConfig, run_generate
from legoeca.shards import open_dataset, shard_examples

N = int(os.environ.get("PERF_MANUALS", 8))
WORKERS = int(os.environ.get("PERF_WORKERS", 2))
ROUNDS = int(os.environ.get("PERF_ROUNDS", 2))


def render_shard(path: str, crop: int, backend: str | None) -> int:
    """Render every image one shard stores, from its manuals and stored predictions."""
    from legoeca.parts import default_catalog
    from legoeca.render import Renderer
    from legoeca.scene import scene_items, step_images

    cat = default_catalog()
    count = 0
    with h5py.File(path, "r") as f:
        size = f["steps"]["image"].shape[1]
    reader_manuals = {}
    with Renderer(size, size, backend=backend) as r:
        from legoeca.manual import Manual

        with h5py.File(path, "r") as f:
            for idx, text in zip(f["manuals"]["index"][:], f["manuals"]["json"][:], strict=True):
                reader_manuals[int(idx)] = Manual.from_json(text.decode())
        for m in reader_manuals.values():
            count += sum(1 for _ in step_images(m, r, cat))
        for ex in shard_examples(Path(path)):
            m = reader_manuals[ex.manual_index]
            history = [p for s in m.steps[: ex.step] for p in s.parts]
            pred = [
                Placement(pid, pose, c)
                for pid, pose, c in zip(ex.part_ids, ex.predicted, ex.colors, strict=True)
            ]
            r.render(scene_items(history + pred, cat), m.camera, masks=False, depth=False)
            for item in scene_items(pred, cat):
                r.render_part(item, m.camera, crop=crop)
            count += 1 + len(pred)
    return count


def column_bytes(folder: Path, examples: int) -> list[tuple[str, float]]:
    """Stored bytes per example of each dataset column, summed over shards, largest first."""
    sizes: dict[str, int] = {}
    for p in sorted(folder.glob("shard-*.h5")):
        with h5py.File(p, "r") as f:
            for table in f:
                for col in f[table]:
                    key = f"{table}/{col}"
                    sizes[key] = sizes.get(key, 0) + f[table][col].id.get_storage_size()
    return sorted(((k, v / examples) for k, v in sizes.items()), key=lambda kv: -kv[1])


def main() -> None:
    from legoeca.render import select_backend

    backend = select_backend(None)
    shard = max(1, N // (2 * WORKERS))  # a few shards per worker, so the load balances
    config = GenerateConfig(manuals=N, seed=0, shard_size=shard, workers=WORKERS, backend=backend)
    wholes, renders = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(ROUNDS):
            out = Path(tmp) / f"ds-{r}"
            t0 = time.perf_counter()
            summary = run_generate(config, out, progress=False, log=lambda m: None)
            wholes.append(time.perf_counter() - t0)
            files = sorted(out.glob("shard-*.h5"))
            t0 = time.perf_counter()
            counts = Parallel(n_jobs=WORKERS, backend="loky")(
                delayed(render_shard)(str(p), config.part_crop, backend) for p in files
            )
            renders.append(time.perf_counter() - t0)
            print(f"round {r + 1}: whole run {wholes[-1]:.1f} s, renders alone {renders[-1]:.1f} s")
        whole, render = min(wholes), min(renders)
        total_bytes = sum(p.stat().st_size for p in files)
        ex = summary.examples
        print(
            f"{N} manuals, {summary.steps} steps, {ex} examples, {WORKERS} workers, "
            f"backend {backend}, images {config.manual.image_size}², crops "
            f"{config.part_crop}²"
        )
        print(summary.format())
        print(f"whole run: {whole:.1f} s wall (fastest of {ROUNDS}), {ex / whole:.2f} examples/s")
        print(
            f"bytes per example: {total_bytes / ex / 1024:.1f} KiB "
            f"({total_bytes / 2**20:.1f} MiB in {len(files)} shards)"
        )
        for key, b in column_bytes(out, ex)[:8]:
            print(f"  {key:<32}{b / 1024:8.1f} KiB/example")
        busy = sum(summary.timings.values())
        split = ", ".join(
            f"{k} {v:.1f} s ({100 * v / busy:.0f}%)"
            for k, v in sorted(summary.timings.items(), key=lambda kv: -kv[1])
        )
        print(f"time split of the last round (summed over workers): {split}")
        print(
            f"renders alone: {render:.1f} s wall for {sum(counts)} images (same {WORKERS} workers, "
            f"fastest of {ROUNDS})"
        )
        _ = open_dataset(out).manifest
    print(f"ratio whole run / renders alone: {whole / render:.2f}x (target <= 3x)")


if __name__ == "__main__":
    sys.exit(main())
