"""`legoeca …`: generate LEGO-ECA, look at it, and describe it. Each command is a thin wrapper."""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import click

from .errors import UserError


def user_errors(fn):
    """Turn a UserError (or a bad file) into a one-line message and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (UserError, FileNotFoundError, PermissionError, IsADirectoryError) as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="legoeca")
def main() -> None:
    """legoeca: regenerate the LEGO-ECA dataset, describe it, and look at it."""


@main.command()
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json"]),
    default="table",
    show_default=True,
    help="Table for people, JSON for programs.",
)
def parts(fmt: str) -> None:
    """List the 72-part vocabulary with footprints, heights, bounds and symmetry."""
    from .parts import default_catalog

    records = [p.to_record() for p in default_catalog()]
    if fmt == "json":
        click.echo(json.dumps(records, indent=1))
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


@main.command()
def doctor() -> None:
    """Print versions and which offscreen rendering backends work here."""
    from .doctor import format_doctor

    click.echo(format_doctor())


@main.command("render-manual")
@click.option("--seed", type=int, default=0, show_default=True, help="Manual seed.")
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
@user_errors
def render_manual(seed: int, out: Path, size: int, backend: str | None) -> None:
    """Generate the manual of a seed and write its step images and JSON for a person to view."""
    from .manual import ManualConfig, generate_manual
    from .render import Renderer
    from .scene import step_images

    manual = generate_manual(seed, ManualConfig(image_size=size))
    out.mkdir(parents=True, exist_ok=True)
    (out / "manual.json").write_text(manual.to_json())
    from PIL import Image

    with Renderer(size, size, backend=backend) as renderer:
        for k, image in enumerate(step_images(manual, renderer)):
            Image.fromarray(image).save(out / f"step_{k + 1:03d}.png")
    click.echo(f"manual {seed}: {len(manual.steps)} steps, {len(manual.placements)} parts -> {out}")


if __name__ == "__main__":
    main()
