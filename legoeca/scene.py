"""Placements → render items, and the clean manual images of a manual's steps."""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from .assembly import Placement
from .colors import rgb
from .manual import Manual
from .parts import Catalog, default_catalog


def scene_items(placements: Iterable[Placement], catalog: Catalog | None = None) -> list:
    """One `RenderItem` per placement: the part's mesh at its pose, in its LDraw colour."""
    from .render import RenderItem

    catalog = catalog or default_catalog()
    return [
        RenderItem(catalog[p.part_id].mesh, p.pose.transform(), rgb(p.color)) for p in placements
    ]


def step_images(manual: Manual, renderer, catalog: Catalog | None = None) -> Iterator[np.ndarray]:
    """The manual image of each step: the ground-truth model after that step.

    docs/CONVENTIONS.md §5. Drawn with `reuse=True`: the renderer keeps the last few frames,
    so an assembler that draws the shape before step k + 1 on the same renderer (that shape is
    step k's model) gets it without drawing it again, if the images are taken one at a time."""
    placed: list[Placement] = []
    for step in manual.steps:
        placed.extend(step.parts)
        yield renderer.render(scene_items(placed, catalog), manual.camera, reuse=True).color
