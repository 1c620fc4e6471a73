"""SCANet as plug-ins of the benchmark (docs/models/scanet.md): its corrector factory and trainer,
with the options each declares, registered the way a third party's are: by the entry points
``scanet`` in the groups ``legoeca.correctors`` and ``legoeca.trainers`` (pyproject.toml;
docs/reference/public-api.md). Importing this module does not import torch; the factory and
the trainer's steps import what they run."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmark.errors import BenchError
from benchmark.trainers import Trainer, TrainJob, TrainStep
from legoeca.plugins import Option

from . import shipped
from .options import CACHE, CONFIG, CORRECTOR_OPTIONS, DEVICE, PRECISION

MAX_EPOCHS = 10_000  # the paper's schedule is 100


def scanet_corrector(env: Any) -> Any:
    """The SCANet corrector built on the env (its options checked against `OPTIONS`)."""
    from .corrector import ScanetCorrector

    return ScanetCorrector(env)


scanet_corrector.OPTIONS = CORRECTOR_OPTIONS  # type: ignore[attr-defined]
scanet_corrector.resolve_options = shipped.resolve_options  # type: ignore[attr-defined]
scanet_corrector.SUMMARY = (  # type: ignore[attr-defined]
    "the paper's learned corrector (shipped weights, or -o checkpoint=RUN/best.pt)"
)


def _train(job: TrainJob) -> str:
    """Train (or resume) a run in `job.out`; the last epoch's numbers."""
    from .config import load_config
    from .train import TrainOptions, train

    if job.out is None:
        raise BenchError("trainer 'scanet' step 'train' needs --out RUN (the run folder)")
    o = job.options
    history = train(
        TrainOptions(
            job.data,
            load_config(o.get("config", CONFIG.default)),
            job.out,
            epochs=o.get("epochs"),
            seed=job.seed,
            resume=job.resume,
            progress=job.progress,
            device=o.get("device", DEVICE.default),
            precision=o.get("precision", PRECISION.default),
            loader_workers=o.get("loader_workers", 0),
            cache=o.get("cache"),
            prepare=job.pool,
        )
    )
    lines = []
    if history:
        last = history[-1]
        lines.append(
            f"epoch {last['epoch']}: val loss {last['val_loss']:.4f}, status acc "
            f"{last['val_status_acc']:.3f} (majority {last['val_majority_acc']:.3f}, AUC "
            f"{last['val_status_auc']:.3f}), paper policy acc {last['val_paper_acc']:.3f}, best "
            f"{last['val_best_acc']:.3f} (assembler {last['val_assembler_acc']:.3f})"
        )
    lines.append(f"wrote {job.out}/last.pt, best.pt, log.csv, curves.png")
    return "\n".join(lines)


def _prepare(job: TrainJob) -> str:
    """Prepare the dataset's inputs once, into the cache that training reads."""
    import time

    from .cache import prepare_cache
    from .config import load_config

    t0 = time.perf_counter()
    config = load_config(job.options.get("config", CONFIG.default))
    summary = prepare_cache(
        job.data, config, job.options.get("cache"), job.pool, job.progress, job.say
    )
    n = sum(summary.examples.values())
    return (
        f"{summary.folder}: {n} examples ({summary.examples['train']} train, "
        f"{summary.examples['val']} val); made {summary.made} cache files, kept "
        f"{summary.kept}, in {time.perf_counter() - t0:.1f} s"
    )


def _tune(job: TrainJob) -> str:
    """Choose the policy and threshold on val; the sweep to `job.out` (default tune.json
    beside the checkpoint)."""
    from .checkpoint import pick_device
    from .engine import Loop
    from .tune import format_tune, tune, write_tune

    checkpoint = Path(job.options["checkpoint"])
    loop = Loop(pick_device(job.options.get("device", DEVICE.default)))
    result = tune(checkpoint, job.data, job.options.get("cache"), loop, progress=job.progress)
    out = job.out if job.out is not None else checkpoint.with_name("tune.json")
    write_tune(result, out)
    return f"{format_tune(result)}\nwrote {out}"


TRAINER = Trainer(
    "scanet",
    {
        "train": TrainStep(
            _train,
            "train on DATA's train split (val each epoch); checkpoints, log and curves in --out",
            (
                CONFIG,
                Option(
                    "epochs",
                    int,
                    bounds=(1, MAX_EPOCHS),
                    help="epochs in all (default: the config's)",
                ),
                DEVICE,
                PRECISION,
                Option(
                    "loader_workers",
                    int,
                    default=0,
                    bounds=(0, 64),
                    help="DataLoader worker processes (the run does not depend on it)",
                ),
                CACHE,
            ),
        ),
        "prepare": TrainStep(
            _prepare,
            "prepare DATA's examples once into the cache training reads (--workers/--executor)",
            (CONFIG, CACHE),
        ),
        "tune": TrainStep(
            _tune,
            "choose the policy and threshold on DATA's val split; the sweep as JSON (--out)",
            (
                Option("checkpoint", Path, required=True, help="trained model RUN/best.pt"),
                CACHE,
                DEVICE,
            ),
        ),
    },
    SUMMARY="SCANet (docs/models/scanet.md): steps train, prepare (the example cache), tune "
    "(on val)",
)
