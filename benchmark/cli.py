"""`legoeca-bench …`: score a corrector on setwise sequential assembly (run, list, score).

Each command is a thin wrapper: the manuals a run is given are chosen by
:class:`benchmark.runfolder.ManualSource`, run by :mod:`benchmark.runner`, written by
:func:`benchmark.report.write_run` and shown by :mod:`benchmark.html_report`; ``score`` and
``report`` read a run folder back through :mod:`benchmark.runfolder`. User mistakes print one
line ``Error: …`` and exit with status 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from benchmark.config import DEFAULT_CPU_S, DEFAULT_MEMORY_GIB
from benchmark.errors import BenchError
from benchmark.step_choice import DEFAULT_RULE, RULES
from benchmark.tracks import DEFAULT_TRACK
from legoeca.clitools import (
    MANUALS,
    SEED,
    WORKERS,
    OneLineErrors,
    executor_options,
    user_errors,
)
from legoeca.manual import MAX_STEPS

MAX_POINTS_PER_PART = 100_000  # ten times the default; more only costs memory

#: ``-o KEY=VALUE``: a plug-in's own options, checked against what it declares.
PLUGIN_OPTIONS = click.option(
    "-o",
    "--option",
    "plugin_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="An option of the plug-in (repeatable; `legoeca-bench list` shows each one's).",
)


#: ``--step-pictures``: which steps the HTML report draws (benchmark.step_choice).
STEP_PICTURES_HELP = (
    "Steps the HTML report draws: browse (every step where a part was wrong, changed or "
    "mis-claimed, and 1 in 10 of the rest, 128 px), all (every step, 256 px) or none."
)


@click.group(cls=OneLineErrors, context_settings={"help_option_names": ["-h", "--help"]})
def main() -> None:
    """legoeca-bench: score assembly error correctors on setwise sequential assembly."""


@main.command("list")
@user_errors
def list_cmd() -> None:
    """Show the known correctors, trainers and tracks, one line each, with their options."""
    from benchmark import trainers
    from benchmark.registry import CORRECTORS, describe
    from benchmark.tracks import TRACKS
    from legoeca.plugins import declared_options, find

    rows = describe()
    width = max(len(name) for name, _ in rows + trainers.describe())
    click.echo("correctors (legoeca-bench run MODEL -o KEY=VALUE):")
    for name, summary in rows:
        click.echo(f"  {name:<{width}}  {summary}")
        for option in declared_options(find(CORRECTORS, name)):
            click.echo(f"  {'':<{width}}    -o {option.describe()}")
    click.echo(f"  {'module:attr':<{width}}  any importable factory(env) or corrector instance")
    click.echo("trainers (legoeca-bench train MODEL [STEP] -o KEY=VALUE):")
    for name, summary in trainers.describe():
        click.echo(f"  {name:<{width}}  {summary}")
        for step_name, step in trainers.load_trainer(name).steps.items():
            click.echo(f"  {'':<{width}}    {step_name}: {step.summary}")
            for option in step.OPTIONS:
                click.echo(f"  {'':<{width}}      -o {option.describe()}")
    click.echo("tracks (legoeca-bench run MODEL --track NAME; docs/reference/tracks.md):")
    for track in TRACKS.values():
        click.echo(f"  {track.name:<{width}}  {track.summary} (default noise {track.noise})")


@main.command()
@click.argument("model")
@click.option(
    "--data",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Dataset folder written by `legoeca generate` (test manuals from it).",
)
@click.option("--split", default="test", show_default=True, help="Split of --data to use.")
@click.option(
    "--limit", type=click.IntRange(1), default=None, help="Use only the first N manuals of --data."
)
@click.option(
    "--manuals",
    "n_manuals",
    type=MANUALS,
    default=None,
    help="Generate N test manuals on the fly (default 150 without --data).",
)
@click.option(
    "--seed",
    type=SEED,
    default=0,
    show_default=True,
    help="Run seed: noise, random draws, CD sampling and the generated manuals.",
)
@click.option(
    "--min-steps",
    type=click.IntRange(1, MAX_STEPS),
    default=None,
    help="Generated manuals: at least this many steps (default: the generator's).",
)
@click.option(
    "--max-steps",
    type=click.IntRange(1, MAX_STEPS),
    default=None,
    help="Generated manuals: at most this many steps (default: the generator's).",
)
@click.option(
    "--assembler",
    default="default",
    show_default=True,
    help="Assembler: `default`, module:attr or an entry point (factory(env), as in generate).",
)
@click.option(
    "--track",
    default=DEFAULT_TRACK,
    show_default=True,
    help="Test setting: eca, unseen (manuals no dataset uses) or style (another drawing style).",
)
@click.option(
    "--noise",
    default=None,
    help="Noise of the assembler's manual image, e.g. gaussian:sigma=10-80 or "
    "gaussian:sigma=0-90,per=manual.  [default: the track's calibrated noise, which "
    "`legoeca-bench list` shows]",
)
@click.option(
    "--corrector-view",
    type=click.Choice(["clean", "noisy"]),
    default="clean",
    show_default=True,
    help="Manual image the corrector sees.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Output folder (default: bench-out/MODEL).",
)
@click.option(
    "--workers",
    type=WORKERS,
    default=1,
    show_default=True,
    help="Parallel processes (results do not depend on it).",
)
@executor_options("manuals")
@click.option(
    "--points-per-part",
    type=click.IntRange(1, MAX_POINTS_PER_PART),
    default=10_000,
    show_default=True,
    help="Surface points per part for the Chamfer distance.",
)
@click.option(
    "--image-size",
    type=click.IntRange(16, 4096),
    default=512,
    show_default=True,
    help="Manual image width and height in pixels.",
)
@click.option(
    "--pictures",
    type=click.IntRange(0),
    default=4,
    show_default=True,
    help="How many figure-9-style step pictures to draw.",
)
@click.option(
    "--step-pictures",
    type=click.Choice(RULES),
    default=DEFAULT_RULE,
    show_default=True,
    help=STEP_PICTURES_HELP,
)
@click.option(
    "--isolation",
    type=click.Choice(["sandbox", "in-process"]),
    default="sandbox",
    show_default=True,
    help="Where the corrector runs: a sealed process (docs/reference/seal.md), or here "
    "(debugging only).",
)
@click.option(
    "--memory-limit",
    type=click.FloatRange(0.25, 4096),
    default=DEFAULT_MEMORY_GIB,
    show_default=True,
    help="GiB of data memory the sealed corrector may hold (docs/reference/seal.md, 'Limits').",
)
@click.option(
    "--cpu-limit",
    type=click.FloatRange(1, 10**7),
    default=DEFAULT_CPU_S,
    show_default=True,
    help="CPU seconds the sealed corrector may spend on one step (all its threads).",
)
@PLUGIN_OPTIONS
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Show a progress bar."
)
@user_errors
def run(
    model: str,
    data: Path | None,
    split: str,
    limit: int | None,
    n_manuals: int | None,
    seed: int,
    min_steps: int | None,
    max_steps: int | None,
    assembler: str,
    track: str,
    noise: str | None,
    corrector_view: str,
    out: Path | None,
    workers: int,
    executor: str,
    scheduler: str | None,
    points_per_part: int,
    image_size: int,
    pictures: int,
    step_pictures: str,
    isolation: str,
    memory_limit: float,
    cpu_limit: float,
    plugin_options: tuple[str, ...],
    progress: bool,
) -> None:
    """Run corrector MODEL (a name from `list`, or module:attr) on the test manuals; its own
    options as -o KEY=VALUE."""
    from benchmark.config import BenchConfig
    from benchmark.html_report import report_runs
    from benchmark.registry import ASSEMBLERS, corrector_options
    from benchmark.report import write_run
    from benchmark.runfolder import REPORT, STEPS, ManualSource
    from benchmark.runner import run_benchmark
    from benchmark.tracks import get_track
    from legoeca.executors import ExecutorConfig, TaskFailed
    from legoeca.plugins import find, parse_pairs

    # an unknown name or option fails here, before any work
    chosen = get_track(track)
    options = corrector_options(model, parse_pairs(plugin_options, BenchError))
    find(ASSEMBLERS, assembler)
    pool = ExecutorConfig(executor, workers, scheduler)
    source = ManualSource.choose(chosen, data, split, limit, n_manuals, min_steps, max_steps)
    config = BenchConfig(
        corrector=model,
        assembler=assembler,
        noise=noise,
        corrector_view=corrector_view,
        track=track,
        image_size=image_size,
        points_per_part=points_per_part,
        seed=seed,
        workers=workers,
        isolation=isolation,
        memory_limit_gib=memory_limit,
        cpu_limit_s=cpu_limit,
        corrector_options=options,
    )
    manuals = source.manuals(chosen, seed, workers if executor == "local" else 1)
    out = out if out is not None else Path("bench-out") / model.replace(":", "_")
    out.mkdir(parents=True, exist_ok=True)
    hidden = [p for p in (data, out) if p is not None]  # covered in the corrector's sandbox
    try:
        results = run_benchmark(
            manuals, config, progress=progress, hidden_paths=hidden, executor=pool
        )
    except TaskFailed as exc:
        click.echo(f"Error: {exc}", err=True)
        sys.exit(1)
    click.echo(write_run(out, results, manuals, config, source, pictures, step_pictures))
    page = report_runs([out], out / REPORT, lambda: manuals, workers, progress, step_pictures)
    where = "no step pictures" if step_pictures == "none" else f"step pictures in {out}/{STEPS}"
    click.echo(f"wrote {page} (open it in a browser; {step_pictures}: {where})")


@main.command()
@click.argument("model")
@click.argument("step", required=False)
@click.option(
    "--data",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Dataset folder written by `legoeca generate`.",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Where the step writes (train: the run folder; see `legoeca-bench list`).",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed.")
@click.option("--resume", is_flag=True, help="Continue the run in OUT.")
@click.option(
    "--workers",
    type=WORKERS,
    default=1,
    show_default=True,
    help="Processes for the trainer's preparation work (its results do not depend on it).",
)
@executor_options("preparation tasks")
@PLUGIN_OPTIONS
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Show a progress bar."
)
@user_errors
def train(
    model: str,
    step: str | None,
    data: Path,
    out: Path | None,
    seed: int,
    resume: bool,
    workers: int,
    executor: str,
    scheduler: str | None,
    plugin_options: tuple[str, ...],
    progress: bool,
) -> None:
    """Run STEP (default: train) of trainer MODEL (a name from `list`, module:attr or an
    entry point) on dataset DATA; the step's own options as -o KEY=VALUE."""
    from benchmark.trainers import TrainJob, step_options, trainer_step
    from legoeca.executors import ExecutorConfig
    from legoeca.plugins import parse_pairs

    chosen, label = trainer_step(model, step)
    options = step_options(chosen, label, parse_pairs(plugin_options, BenchError))
    pool = ExecutorConfig(executor, workers, scheduler)
    job = TrainJob(data, out, seed, resume, pool, progress, options, _say)
    click.echo(chosen.run(job))


def _say(msg: str) -> None:
    click.echo(msg, err=True)


@main.command()
@click.argument("per_part", type=click.Path(dir_okay=False, path_type=Path))
@user_errors
def score(per_part: Path) -> None:
    """Recompute every metric except CD from a per_part.csv and print the table."""
    from benchmark.metrics import read_per_part, score_setwise
    from benchmark.report import format_table, table_title
    from benchmark.runfolder import run_names

    df = read_per_part(per_part)
    try:
        metrics = score_setwise(df)
    except ValueError as exc:
        raise BenchError(f"{per_part}: {exc}") from None
    name, track = run_names(per_part.parent)
    click.echo(format_table(metrics, table_title(name, df, track), name))


@main.command()
@click.argument("runs", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="HTML file to write (default with one run: RUN/report.html).",
)
@click.option(
    "--workers",
    type=WORKERS,
    default=1,
    show_default=True,
    help="Processes drawing missing step pictures.",
)
@click.option(
    "--step-pictures",
    type=click.Choice(RULES),
    default=None,
    help=STEP_PICTURES_HELP + "  [default: keep what is drawn, else the run's rule]",
)
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Show a progress bar."
)
@user_errors
def report(
    runs: tuple[Path, ...],
    out: Path | None,
    workers: int,
    step_pictures: str | None,
    progress: bool,
) -> None:
    """Write the HTML report of run folder RUN, or of several runs side by side."""
    from benchmark.html_report import report_runs
    from benchmark.runfolder import REPORT

    if out is None:
        if len(runs) > 1:
            raise BenchError("give --out FILE.html to compare several runs")
        out = runs[0] / REPORT
    page = report_runs(list(runs), out, workers=workers, progress=progress, rule=step_pictures)
    click.echo(f"wrote {page}")
