"""Generation throughput, the old renderer against the new (for `make perf`, not a test).

Generates N manuals of a preset (default `paper`: 9 noisy copies per step) twice on the same
manuals, with the same workers: once as legoeca does now and once as the code before the render
floor's rework (docs/notes/2026-12-render-floor.md, "The draw pass"): each part crop cut from a full
frame and resized (`full_frame_crop` below, reachable only here), every frame drawn by pyrender's
own forward pass instead of `legoeca.render.draw`'s, on a page filled afresh (`old_code`). Then
re-renders exactly the images the dataset holds (step images, erroneous renders, part crops) both
ways: the render floor. Time is CPU seconds summed over the workers (each task's own process
time, every thread of the renderer included), so the ratios hold on a shared machine. Reports
the whole run and the floor old/new, their projection to the preset's manuals on 2 workers, the
figure-3 mix of both runs, bytes per example, and how the new crops differ from the old ones
(mean and max absolute pixel difference, mask IoU, the square's offset).
`--out DIR` also writes `perf_generate.json`.

    python perf/perf_generate.py --manuals 16 --workers 2 --out /tmp/pg
    python perf/perf_generate.py --manuals 1 --workers 1 --image-size 64 --steps 2   # seconds
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
from joblib import Parallel, delayed

from legoeca.assembly import STATUSES, Placement
from legoeca.genconfig import GenerateConfig
from legoeca.generate import make_shard
from legoeca.manual import Manual, ManualConfig
from legoeca.noise import NoiseConfig
from legoeca.presets import get_preset
from legoeca.render import draw
from legoeca.render.renderer import (
    CROP_MARGIN,
    Renderer,
    RenderItem,
    RenderResult,
    shrink_color,
    shrink_nearest,
)
from legoeca.shards import shard_examples

HOURS_WORKERS = 2  # the projection's workers (the preset's reference: 2 cores)


# ---------------------------------------------------------------- the crops of the code before
def mask_square(mask: np.ndarray, margin: float = CROP_MARGIN) -> tuple[int, int, int]:
    """(top, left, side) of the square around a full frame's True pixels, `margin` of their
    extent free (the whole frame, centred, if none): the old crop's square."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        side = max(mask.shape)
        return (mask.shape[0] - side) // 2, (mask.shape[1] - side) // 2, side
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    side = int(np.ceil(max(r1 - r0, c1 - c0) * (1.0 + 2.0 * margin))) + 2
    return int(round((r0 + r1 - side) / 2)), int(round((c0 + c1 - side) / 2)), side


def _cut(img: np.ndarray, box: tuple[int, int, int], fill: float) -> np.ndarray:
    """The square `box` of `img`, padded with `fill` where it leaves the image."""
    top, left, side = box
    out = np.full((side, side) + img.shape[2:], fill, img.dtype)
    r0, c0 = max(top, 0), max(left, 0)
    r1, c1 = min(top + side, img.shape[0]), min(left + side, img.shape[1])
    if r1 > r0 and c1 > c0:
        out[r0 - top : r1 - top, c0 - left : c1 - left] = img[r0:r1, c0:c1]
    return out


def full_frame_crop(
    renderer: Renderer,
    item: RenderItem,
    camera,
    crop: int | None = None,
    *,
    color: bool = True,
    masks: bool = False,
    depth: bool = False,
) -> RenderResult:
    """The old `Renderer.render_part`: draw the full frame, cut `mask_square` out of it and
    resize it to `crop` (bilinear colour, nearest masks)."""
    full = renderer.render([item], camera, color=color, masks=True, depth=False)
    if crop is None:
        return full
    box = mask_square(full.masks >= 0)
    out = RenderResult()
    if color:
        out.color = shrink_color(_cut(full.color, box, 255), crop)
    if masks:
        out.masks = shrink_nearest(_cut(full.masks, box, -1), crop)
    return out


def full_page(renderer: Renderer, rgb: tuple[int, int, int]) -> np.ndarray:
    """The old blank frame: `np.full`'s broadcast fill on every frame."""
    return np.full((renderer.height, renderer.width, 3), rgb, np.uint8)


@contextlib.contextmanager
def old_code(old: bool) -> Iterator[None]:
    """While open (and `old`), this process renders as the code before: every
    `Renderer.render_part` is the full-frame crop, every blank frame is filled afresh, and every
    `Renderer` made draws with pyrender's own forward pass (`legoeca.render.draw` not
    installed)."""
    if not old:
        yield
        return
    saved = Renderer.render_part, Renderer._paper, draw.install
    Renderer.render_part, Renderer._paper = full_frame_crop, full_page
    draw.install = lambda offscreen: None
    try:
        yield
    finally:
        Renderer.render_part, Renderer._paper, draw.install = saved


# ---------------------------------------------------------------- timed tasks (in the workers)
def generate_shard(config: GenerateConfig, shard: int, out: str, old: bool) -> float:
    """Write one shard (the generator's own `make_shard`); its CPU seconds."""
    t0 = time.process_time()
    with old_code(old):
        make_shard(config, shard, Path(out))
    return time.process_time() - t0


def render_shard(path: str, crop: int, backend: str | None, old: bool) -> tuple[int, float]:
    """Render every image one shard stores, from its manuals and stored predictions: (images,
    CPU seconds)."""
    from legoeca.parts import default_catalog
    from legoeca.scene import scene_items, step_images

    t0 = time.process_time()
    cat = default_catalog()
    count = 0
    with h5py.File(path, "r") as f:
        size = f["steps"]["image"].shape[1]
        manuals = {
            int(i): Manual.from_json(t.decode())
            for i, t in zip(f["manuals"]["index"][:], f["manuals"]["json"][:], strict=True)
        }
    with old_code(old), Renderer(size, size, backend=backend) as r:
        for m in manuals.values():
            count += sum(1 for _ in step_images(m, r, cat))
        for ex in shard_examples(Path(path)):
            m = manuals[ex.manual_index]
            history = [p for s in m.steps[: ex.step] for p in s.parts]
            pred = [
                Placement(pid, pose, c)
                for pid, pose, c in zip(ex.part_ids, ex.predicted, ex.colors, strict=True)
            ]
            r.render(scene_items(history + pred, cat), m.camera, masks=False, depth=False)
            for item in scene_items(pred, cat):
                r.render_part(item, m.camera, crop=crop)
            count += 1 + len(pred)
    return count, time.process_time() - t0


# ---------------------------------------------------------------- comparisons
def crop_differences(folder: Path, crop: int, backend: str | None, limit: int) -> dict:
    """New crops against old on the first `limit` predicted parts of a dataset (a fixed set):
    mean and max absolute pixel difference (0..255), mask IoU, and how far the new square
    (`Renderer.crop_square`) lies from the old one (`mask_square`), in frame pixels."""
    from legoeca.parts import default_catalog
    from legoeca.scene import scene_items

    cat = default_catalog()
    diffs, ious, offsets, supersampled = [], [], [], 0
    shard = sorted(folder.glob("shard-*.h5"))[0]
    with h5py.File(shard, "r") as f:
        size = f["steps"]["image"].shape[1]
        manuals = {
            int(i): Manual.from_json(t.decode())
            for i, t in zip(f["manuals"]["index"][:], f["manuals"]["json"][:], strict=True)
        }
    with Renderer(size, size, backend=backend) as r:
        for ex in shard_examples(shard):
            cam = manuals[ex.manual_index].camera
            pred = [Placement(*a) for a in zip(ex.part_ids, ex.predicted, ex.colors, strict=True)]
            for item in scene_items(pred, cat):
                new = r.render_part(item, cam, crop=crop, masks=True)
                old = full_frame_crop(r, item, cam, crop, masks=True)
                full = r.render([item], cam, color=False, masks=True, depth=False).masks >= 0
                square = r.crop_square(item, cam)
                offsets.append(square_offset(square, mask_square(full)))
                supersampled += square[2] > crop
                diffs.append(np.abs(new.color.astype(np.int16) - old.color).ravel())
                a, b = new.masks >= 0, old.masks >= 0
                ious.append((a & b).sum() / max((a | b).sum(), 1))
                if len(ious) == limit:
                    break
            if len(ious) == limit:
                break
    d = np.concatenate(diffs)
    return {
        "crops": len(ious),
        "supersampled": int(supersampled),
        "mean_abs": float(d.mean()),
        "max_abs": int(d.max()),
        "share_over_32": float((d > 32).mean()),
        "mask_iou_mean": float(np.mean(ious)),
        "mask_iou_min": float(np.min(ious)),
        "square_offset_max": int(max(offsets)),
        "square_offset_over_1": int(sum(o > 1 for o in offsets)),
    }


def square_offset(a: tuple[int, int, int], b: tuple[int, int, int]) -> int:
    """The largest distance (pixels) between the matching edges of two (top, left, side)
    squares."""
    (t0, l0, s0), (t1, l1, s1) = a, b
    return max(abs(t0 - t1), abs(l0 - l1), abs(t0 + s0 - t1 - s1), abs(l0 + s0 - l1 - s1))


def dataset_facts(folder: Path) -> dict:
    """Examples, steps, part statuses (the figure-3 mix) and bytes of a dataset's shards."""
    statuses = dict.fromkeys(STATUSES, 0)
    examples = steps = 0
    files = sorted(folder.glob("shard-*.h5"))
    for p in files:
        with h5py.File(p, "r") as f:
            examples += int(f.attrs["examples"])
            steps += int(f.attrs["steps"])
            for s in f["example_parts"]["status"][:]:
                statuses[STATUSES[int(s)]] += 1
    parts = max(sum(statuses.values()), 1)
    return {
        "examples": examples,
        "steps": steps,
        "mix": {k: 100.0 * v / parts for k, v in statuses.items()},
        "bytes": sum(p.stat().st_size for p in files),
    }


def same_labels(a: Path, b: Path) -> bool:
    """Whether two datasets hold the same examples and labels (every column but the crops)."""
    for pa, pb in zip(sorted(a.glob("shard-*.h5")), sorted(b.glob("shard-*.h5")), strict=True):
        with h5py.File(pa, "r") as fa, h5py.File(pb, "r") as fb:
            for table in fa:
                for col in fa[table]:
                    if (table, col) != ("example_parts", "image") and not np.array_equal(
                        fa[table][col][:], fb[table][col][:]
                    ):
                        return False
    return True


# ---------------------------------------------------------------- the run
def run(
    manuals: int,
    workers: int,
    preset: str,
    image_size: int,
    steps: int | None,
    compare: int,
    tmp: Path,
) -> dict:
    """Both runs and both floors on the same manuals; the report as a dict."""
    from legoeca.render import select_backend

    backend = select_backend(None)
    p = get_preset(preset)
    manual = ManualConfig(image_size=image_size)
    if steps is not None:
        manual = replace(manual, min_steps=steps, max_steps=steps, mean_steps=float(steps))
    shard = max(1, manuals // (2 * workers))  # a few shards per worker, so the load balances
    config = GenerateConfig(
        manuals=manuals,
        shard_size=shard,
        noise=NoiseConfig.parse(p.noise),
        manual=manual,
        workers=workers,
        backend=backend,
    )
    report: dict = {"manuals": manuals, "workers": workers, "preset": preset, "backend": backend}
    pool = Parallel(n_jobs=workers, backend="loky")
    for code, old in (("new", False), ("old", True)):  # new first: it pays the warm-up
        out = tmp / code
        out.mkdir()
        t0 = time.perf_counter()
        cpu = pool(
            delayed(generate_shard)(config, i, str(out), old) for i in range(config.n_shards)
        )
        wall = time.perf_counter() - t0
        report[code] = {"whole_cpu_s": sum(cpu), "whole_wall_s": wall, **dataset_facts(out)}
    files = sorted((tmp / "new").glob("shard-*.h5"))
    for code, old in (("new", False), ("old", True)):  # new first: it pays the warm-up
        t0 = time.perf_counter()
        done = pool(delayed(render_shard)(str(f), config.part_crop, backend, old) for f in files)
        report[code]["floor_wall_s"] = time.perf_counter() - t0
        report[code]["floor_cpu_s"] = sum(c for _, c in done)
        report[code]["images"] = sum(n for n, _ in done)
    for code in ("old", "new"):
        r = report[code]
        r["cpu_s_per_manual"] = r["whole_cpu_s"] / manuals
        r["whole_hours"] = r["whole_cpu_s"] / manuals * p.manuals / HOURS_WORKERS / 3600
        r["floor_hours"] = r["floor_cpu_s"] / manuals * p.manuals / HOURS_WORKERS / 3600
        r["kib_per_example"] = r["bytes"] / max(r["examples"], 1) / 1024
    report["ratio_whole"] = report["new"]["whole_cpu_s"] / report["old"]["whole_cpu_s"]
    report["ratio_floor"] = report["new"]["floor_cpu_s"] / report["old"]["floor_cpu_s"]
    report["same_labels"] = same_labels(tmp / "old", tmp / "new")
    report["crops"] = crop_differences(tmp / "new", config.part_crop, backend, compare)
    return report


def format_report(r: dict) -> str:
    """The report as a readable table."""
    o, n = r["old"], r["new"]
    rows = [
        ("whole run, CPU s (all workers)", "whole_cpu_s", "{:.1f}"),
        ("whole run, wall s", "whole_wall_s", "{:.1f}"),
        ("CPU s per manual", "cpu_s_per_manual", "{:.2f}"),
        (f"whole, projected h ({HOURS_WORKERS} workers)", "whole_hours", "{:.2f}"),
        ("render floor, CPU s", "floor_cpu_s", "{:.1f}"),
        ("render floor, wall s", "floor_wall_s", "{:.1f}"),
        (f"floor, projected h ({HOURS_WORKERS} workers)", "floor_hours", "{:.2f}"),
        ("images re-rendered", "images", "{}"),
        ("examples", "examples", "{}"),
        ("KiB per example", "kib_per_example", "{:.1f}"),
    ]
    lines = [
        f"preset {r['preset']}: {r['manuals']} manuals, {r['workers']} workers, "
        f"backend {r['backend']}",
        f"{'':42}{'old':>10}{'new':>10}{'new/old':>10}",
    ]
    for label, key, fmt in rows:
        ratio = n[key] / o[key] if o[key] else float("nan")
        lines.append(f"{label:42}{fmt.format(o[key]):>10}{fmt.format(n[key]):>10}{ratio:>9.2f}x")
    for code, d in (("old", o), ("new", n)):
        mix = ", ".join(f"{k} {v:.1f}%" for k, v in d["mix"].items())
        lines.append(f"figure-3 mix, {code}: {mix}")
    lines.append(f"same examples and labels (every column but the crops): {r['same_labels']}")
    c = r["crops"]
    lines.append(
        f"crops, new against old on {c['crops']} parts ({c['supersampled']} drawn at 2x): "
        f"mean |diff| {c['mean_abs']:.2f}, max {c['max_abs']}, "
        f"{100 * c['share_over_32']:.1f}% of values off by > 32; mask IoU mean "
        f"{c['mask_iou_mean']:.3f}, min {c['mask_iou_min']:.3f}; square offset max "
        f"{c['square_offset_max']} px ({c['square_offset_over_1']} over 1 px)"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manuals", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--image-size", type=int, default=512)
    ap.add_argument("--steps", type=int, default=None, help="steps per manual (default: random)")
    ap.add_argument("--compare", type=int, default=400, help="crops compared old against new")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        report = run(
            args.manuals,
            args.workers,
            args.preset,
            args.image_size,
            args.steps,
            args.compare,
            Path(tmp),
        )
    print(format_report(report))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "perf_generate.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    main()
    sys.exit(0)
