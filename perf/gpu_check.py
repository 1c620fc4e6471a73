"""A prepared GPU check of SCANet's training path, sized for a lent machine (16 cores, one GPU,
under 8 minutes): generate a small dataset with every core, prepare its SCANet inputs with
every core, train `paper` for a few hundred steps, and time EGL rendering on the GPU driver.

Reports (a table on stdout, `gpu_check.json` in --out): generation and preparation rates,
training steps/s and examples/s, peak GPU memory, the share of the training time spent waiting
for data, and the EGL frame time with the GL renderer's name (an NVIDIA name means the GPU
draws, `llvmpipe` means Mesa's CPU rasteriser). With `--device cpu --config tiny` it runs
anywhere in seconds (tests/test_perf_scripts.py).

    python perf/gpu_check.py --out $OUT                 # on the lent machine
    python perf/gpu_check.py --device cpu --config tiny --manuals 2 --steps 3 \
        --image-size 64 --egl-frames 2 --out /tmp/g
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

EGL_PROBE = r"""
import json, sys, time
from legoeca.manual import ManualConfig, generate_manual
from legoeca.parts import default_catalog
from legoeca.render.renderer import Renderer
from legoeca.scene import scene_items
size, frames = int(sys.argv[1]), int(sys.argv[2])
catalog = default_catalog()
manual = generate_manual(1, ManualConfig(image_size=size))
placed = [p for s in manual.steps for p in s.parts]
items = scene_items(placed, catalog)
with Renderer(size, size, backend="egl") as r:
    r.render(items, manual.camera)
    from OpenGL.GL import GL_RENDERER, glGetString
    name = glGetString(GL_RENDERER)
    t0 = time.perf_counter()
    for _ in range(frames):
        r.render(items, manual.camera, depth=False)
    ms = (time.perf_counter() - t0) / frames * 1e3
print(json.dumps({"renderer": name.decode() if name else None, "ms_per_frame": ms,
                  "parts": len(items), "size": size}))
"""


def egl_speed(size: int, frames: int) -> dict:
    """EGL frame time (colour + masks) of a whole generated model, in a fresh process."""
    env = {**os.environ, "PYOPENGL_PLATFORM": "egl"}
    res = subprocess.run(
        [sys.executable, "-c", EGL_PROBE, str(size), str(frames)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "failed"}
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--manuals", type=int, default=48)
    ap.add_argument("--config", default="paper")
    ap.add_argument("--steps", type=int, default=300, help="training steps (batches)")
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--precision", default="bf16")
    ap.add_argument("--loader-workers", type=int, default=None, help="default: cores - 2")
    ap.add_argument("--workers", type=int, default=None, help="default: every core")
    ap.add_argument("--image-size", type=int, default=512, help="manual images (and EGL frames)")
    ap.add_argument("--egl-frames", type=int, default=50)
    args = ap.parse_args(argv)

    import torch

    from benchmark.scanet.cache import CachedExamples, prepare_cache
    from benchmark.scanet.checkpoint import build_model, pick_device
    from benchmark.scanet.config import load_config
    from benchmark.scanet.engine import Loop, train_one_epoch
    from legoeca.executors import ExecutorConfig
    from legoeca.genconfig import GenerateConfig
    from legoeca.generate import run_generate
    from legoeca.manual import ManualConfig

    cores = os.cpu_count() or 1
    workers = args.workers or cores
    loader_workers = max(0, cores - 2) if args.loader_workers is None else args.loader_workers
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict = {"cores": cores, "config": args.config, "precision": args.precision}

    t0 = time.perf_counter()
    data = args.out / "data"
    gen = GenerateConfig(
        manuals=args.manuals,
        seed=5,
        shard_size=1,
        splits=(0.9, 0.1, 0.0),  # training is what is timed: no test split
        workers=workers,
        manual=ManualConfig(image_size=args.image_size),
    )
    summary = run_generate(gen, data, progress=False, log=lambda _: None)
    report["generate_s"] = time.perf_counter() - t0
    report["examples"] = summary.examples

    config = load_config(args.config)
    t0 = time.perf_counter()
    cache = prepare_cache(data, config, None, ExecutorConfig(workers=workers), progress=False)
    prep_s = time.perf_counter() - t0
    prepared = sum(cache.examples.values())
    report["prepare_s"] = prep_s
    report["prepare_examples_per_s_per_core"] = prepared / prep_s / workers
    report["cache_bytes_per_example"] = sum(p.stat().st_size for p in cache.folder.iterdir()) / max(
        prepared, 1
    )

    device = pick_device(args.device)
    loop = Loop(device, args.precision, loader_workers)
    torch.manual_seed(0)
    model, _ = build_model(config)
    model.to(device)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr)
    train = CachedExamples(cache.folder, "train")
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    done, seconds, waited, seen, epoch = 0, 0.0, 0.0, 0, 0
    while done < args.steps and len(train):
        stats = train_one_epoch(
            model,
            optimiser,
            train,
            config,
            loop,
            epoch,
            progress=False,
            max_steps=args.steps - done,
        )
        done, seconds = done + stats.steps, seconds + stats.seconds
        waited, seen, epoch = waited + stats.data_wait, seen + stats.examples, epoch + 1
    report.update(
        train_steps=done,
        train_s=seconds,
        steps_per_s=done / max(seconds, 1e-9),
        examples_per_s=seen / max(seconds, 1e-9),
        data_wait_share=waited / max(seconds, 1e-9),
        loader_workers=loader_workers,
        device=str(device),
        gpu=torch.cuda.get_device_name(device) if device.type == "cuda" else None,
        peak_gpu_gib=(
            torch.cuda.max_memory_allocated(device) / 2**30 if device.type == "cuda" else None
        ),
    )
    report["egl"] = egl_speed(args.image_size, args.egl_frames)
    (args.out / "gpu_check.json").write_text(json.dumps(report, indent=1) + "\n")
    for key, value in report.items():
        shown = f"{value:.4g}" if isinstance(value, float) else value
        print(f"{key:34s} {shown}")
    return report


if __name__ == "__main__":
    main()
