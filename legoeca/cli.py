"""`legoeca …`: generate LEGO-ECA, look at it, and describe it. Each command is a thin wrapper."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .clitools import (
    MANUALS,
    MAX_MANUALS,
    SEED,
    WORKERS,
    OneLineErrors,
    executor_options,
    user_errors,
)
from .errors import UserError
from .presets import PRESETS, get_preset


@click.group(cls=OneLineErrors, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="legoeca")
def main() -> None:
    """legoeca: regenerate the LEGO-ECA dataset, describe it, and look at it."""


@main.command()
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json", "markdown"]),
    default="table",
    show_default=True,
    help="Table for people, JSON for programs, Markdown for docs/reference/conventions.md §2.",
)
def parts(fmt: str) -> None:
    """List the 72-part vocabulary with footprints, heights, bounds and symmetry."""
    from .parts import default_catalog

    records = [p.to_record() for p in default_catalog()]
    if fmt == "json":
        click.echo(json.dumps(records, indent=1))
        return
    if fmt == "markdown":
        click.echo(parts_markdown(records))
        return
    head = f"{'id':<7}{'kind':<8}{'footprint':<10}{'h':>3}  {'yaw classes':<12}{'studs':>6}  name"
    click.echo(head)
    click.echo("-" * len(head))
    for r in records:
        fp = "x".join(map(str, r["footprint"]))
        yc = ",".join(map(str, r["yaw_classes"]))
        click.echo(
            f"{r['id']:<7}{r['kind']:<8}{fp:<10}{r['height_plates']:>3}  {yc:<12}"
            f"{r['studs']:>6}  {r['name']}"
        )
    click.echo(f"{len(records)} parts")


SYMMETRY = {1: "4-fold", 2: "2-fold", 4: "none"}  # by the number of distinct yaw classes


def parts_markdown(records: list[dict]) -> str:
    """The vocabulary as a Markdown table (the one in docs/reference/conventions.md §2 is this
    output)."""
    lines = [
        "| id | name | kind | footprint | height (plates) | yaw classes | symmetry | studs "
        "| anti-studs | base plate |",
        "|---|---|---|---|---:|---|---|---:|---:|---|",
    ]
    for r in records:
        fp = " × ".join(map(str, r["footprint"]))
        yc = ",".join(map(str, r["yaw_classes"]))
        sym = SYMMETRY[len(set(r["yaw_classes"]))]
        base = "yes" if r["baseplate"] else ""
        lines.append(
            f"| {r['id']} | {r['name']} | {r['kind']} | {fp} | {r['height_plates']} | {yc} "
            f"| {sym} | {r['studs']} | {r['antistuds']} | {base} |"
        )
    return "\n".join(lines)


@main.command()
@click.option(
    "--check", is_flag=True, help="Exit 1 unless the backend a run would use works (healthcheck)."
)
def doctor(check: bool) -> None:
    """Print versions and which offscreen rendering backends work here."""
    from . import doctor as doc

    probes = doc.probe_backends(doc.SUPPORTED)
    click.echo(doc.format_doctor(doc.doctor_report(probes)))
    if check and not doc.backend_works(probes):
        click.echo("Error: no offscreen GL backend that a run would use works here", err=True)
        sys.exit(1)


@main.command("render-manual")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Manual seed.")
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for step images and manual.json.",
)
@click.option(
    "--size",
    type=click.IntRange(64, 4096),
    default=512,
    show_default=True,
    help="Image width and height in pixels.",
)
@click.option(
    "--backend",
    type=click.Choice(["egl", "osmesa"]),
    default=None,
    help="Offscreen GL backend (default: automatic, or $PYOPENGL_PLATFORM).",
)
@click.option(
    "--style",
    default="plain",
    show_default=True,
    help="Drawing style: plain (the renderer's own) or booklet (the benchmark's style track).",
)
@user_errors
def render_manual(seed: int, out: Path, size: int, backend: str | None, style: str) -> None:
    """Generate the manual of a seed and write its step images and JSON for a person to view."""
    from .manual import ManualConfig, generate_manual
    from .render import Renderer
    from .render.styles import get_style
    from .scene import step_images

    drawing = get_style(style)  # an unknown name fails here, before any work
    manual = generate_manual(seed, ManualConfig(image_size=size))
    out.mkdir(parents=True, exist_ok=True)
    (out / "manual.json").write_text(manual.to_json())
    from PIL import Image

    with Renderer(size, size, backend=backend) as renderer:
        for k, image in enumerate(step_images(manual, renderer, style=drawing)):
            Image.fromarray(image).save(out / f"step_{k + 1:03d}.png")
    click.echo(f"manual {seed}: {len(manual.steps)} steps, {len(manual.placements)} parts -> {out}")


@main.command()
@click.option(
    "--manuals",
    type=MANUALS,
    default=1429,
    show_default=True,
    help="How many manuals (1429 is the paper's scale; with --preset paper, about 120k examples).",
)
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESETS)),
    default=None,
    help="A named dataset: 'paper' sets the noise copies so the examples after de-duplication "
    "match the paper (~120k at 1429 manuals); --manuals/--noise given here still win. The "
    "projected time and disk are printed before it starts.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Dataset folder (shards + manifest.json); an existing one is resumed.",
)
@click.option("--workers", type=WORKERS, default=None, help="Parallel shards [default: CPU cores].")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Master seed.")
@click.option(
    "--shard-size",
    type=MANUALS,
    default=None,
    help="Manuals per shard [default: the size a resumed folder records, else one 32nd of "
    "--manuals rounded up, 1 to 16, whatever --workers is].",
)
@click.option(
    "--noise",
    "noise_text",
    default="gaussian",
    show_default=True,
    help="MODEL[:sigma=A-B|A/B/C,mean=M,copies=A-B]; models gaussian, scanet-uint8.",
)
@click.option(
    "--assembler",
    default="default",
    show_default=True,
    help="'default', module:attr or an entry point (factory(env) -> Assembler).",
)
@click.option(
    "-o",
    "--option",
    "assembler_options",
    multiple=True,
    metavar="KEY=VALUE",
    help="An option the assembler declares (repeatable; "
    "docs/reference/writing-an-assembler.md, 'Loading and options').",
)
@click.option(
    "--image-size",
    type=click.IntRange(64, 4096),
    default=512,
    show_default=True,
    help="Manual image width and height in pixels.",
)
@click.option(
    "--part-crop",
    type=click.IntRange(8, 1024),
    default=128,
    show_default=True,
    help="Side in pixels of each part's image.",
)
@click.option(
    "--steps",
    "steps_text",
    default=None,
    help="Steps per manual as MIN-MAX [default: the manual generator's 10-45].",
)
@click.option(
    "--backend",
    type=click.Choice(["egl", "osmesa"]),
    default=None,
    help="Offscreen GL backend (default: automatic, or $PYOPENGL_PLATFORM).",
)
@executor_options("shards")
@click.option(
    "--retries",
    type=click.IntRange(0, 100),
    default=2,
    show_default=True,
    help="Dask executors: new tries of a shard whose task failed or whose worker died.",
)
@click.option(
    "--shard-index",
    type=click.IntRange(0, MAX_MANUALS),
    default=0,
    show_default=True,
    help="Job arrays: this job makes shards I, I+K, I+2K, … (see `legoeca merge`).",
)
@click.option(
    "--shard-count",
    type=click.IntRange(1, MAX_MANUALS),
    default=1,
    show_default=True,
    help="Job arrays: K, the jobs.",
)
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Show a progress bar."
)
@user_errors
@click.pass_context
def generate(
    ctx: click.Context,
    manuals: int,
    preset: str | None,
    out: Path,
    workers: int | None,
    seed: int,
    shard_size: int | None,
    noise_text: str,
    assembler: str,
    assembler_options: tuple[str, ...],
    image_size: int,
    part_crop: int,
    steps_text: str | None,
    backend: str | None,
    executor: str,
    scheduler: str | None,
    retries: int,
    shard_index: int,
    shard_count: int,
    progress: bool,
) -> None:
    """Generate (or resume) LEGO-ECA: labelled assembler errors in HDF5 shards."""
    from .executors import ExecutorConfig, TaskFailed
    from .genconfig import GenerateConfig, parse_steps
    from .generate import ManualFailed, default_workers, recorded_shard_size, run_generate
    from .manual import ManualConfig
    from .noise import NoiseConfig
    from .plugins import ASSEMBLERS, check_options, find, parse_pairs

    given_options = parse_pairs(assembler_options)
    checked = check_options(ASSEMBLERS, assembler, find(ASSEMBLERS, assembler), given_options)
    chosen = get_preset(preset) if preset else None
    if chosen is not None:
        # the preset's values, unless given on the command line
        given = click.core.ParameterSource.COMMANDLINE
        if ctx.get_parameter_source("manuals") != given:
            manuals = chosen.manuals
        if ctx.get_parameter_source("noise_text") != given:
            noise_text = chosen.noise
    try:
        manual = ManualConfig(image_size=image_size, **parse_steps(steps_text))
    except ValueError as exc:
        raise UserError(f"--steps {steps_text!r}: {exc}") from None
    if shard_size is None:  # a resumed folder's own size, else GenerateConfig's default
        shard_size = recorded_shard_size(out)
    config = GenerateConfig(
        manuals=manuals,
        seed=seed,
        shard_size=shard_size,
        noise=NoiseConfig.parse(noise_text),
        manual=manual,
        assembler=assembler,
        assembler_options=checked,
        part_crop=part_crop,
        workers=default_workers() if workers is None else workers,
        backend=backend,
    )
    pool = ExecutorConfig(executor, config.workers, scheduler, retries)
    if chosen is not None:
        click.echo(chosen.projection(config.manuals, config.workers, config.n_shards))
    try:
        summary = run_generate(
            config,
            out,
            progress=progress,
            log=lambda m: click.echo(m),
            executor=pool,
            shard_index=shard_index,
            shard_count=shard_count,
        )
    except (ManualFailed, TaskFailed) as exc:
        click.echo(f"Error: {exc}", err=True)
        sys.exit(1)
    click.echo(summary.format())


@main.command()
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.argument("parts", nargs=-1, required=True, type=click.Path(file_okay=False, path_type=Path))
@user_errors
def merge(out: Path, parts: tuple[Path, ...]) -> None:
    """Join the part folders of a job array (--shard-index/--shard-count) into dataset OUT."""
    from .shards.merge import merge_parts

    m = merge_parts(out, parts)
    click.echo(
        f"{out}: merged {len(parts)} parts, {len(m.shards)} shards, "
        f"{sum(s.manuals for s in m.shards)} manuals, {m.examples} examples"
    )


@main.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@user_errors
def validate(folder: Path) -> None:
    """Check every shard of a dataset against its manifest (presence, sha256, schema, counts)."""
    from .card import check_card
    from .shards import validate as check

    m = check(folder)
    note = check_card(folder, m)
    click.echo(
        f"{folder}: OK, {len(m.shards)} shards, {sum(s.manuals for s in m.shards)} "
        f"manuals, {m.examples} examples; {note}"
    )


@main.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--example",
    "index",
    type=click.IntRange(0),
    default=0,
    show_default=True,
    help="Example number, counting from 0 over the whole dataset.",
)
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="PNG file to write.",
)
@user_errors
def show(folder: Path, index: int, out: Path) -> None:
    """Draw one example: clean and noisy manual image, erroneous render, each part labelled."""
    from .show import show_example

    show_example(folder, index, out)
    click.echo(f"example {index} -> {out}")


@main.command()
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for fig3a/b/c (.png + .csv) and summary.json.",
)
@click.option(
    "--allow-partial",
    is_flag=True,
    help="Report on the intact shards of an incomplete or damaged dataset.",
)
@click.option(
    "--card",
    is_flag=True,
    help="Also add the figures to the dataset card (FOLDER/README.md, croissant.json, card/).",
)
@user_errors
def stats(folder: Path, out: Path, allow_partial: bool, card: bool) -> None:
    """Draw the paper's figure-3 distributions of a generated dataset, and write them as tables."""
    from .stats import compute_stats, format_summary, write_stats

    if card and allow_partial:
        raise UserError("--card describes a whole dataset; it cannot be used with --allow-partial")
    result = write_stats(compute_stats(folder, allow_partial=allow_partial), out)
    click.echo(format_summary(result))
    click.echo(f"wrote fig3a/b/c (.png, .csv) and summary.json to {out}")
    if card:
        from .card import add_stats
        from .shards import validate as check

        add_stats(folder, check(folder), result, out)
        click.echo(f"added the figures to the card: {folder}/README.md, croissant.json, card/")


if __name__ == "__main__":
    main()
