"""Placements → render items, and the clean manual images of a manual's steps."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from .assembly import Placement
from .colors import rgb
from .manual import Manual
from .parts import Catalog, default_catalog

if TYPE_CHECKING:
    from .render.styles import Style

__all__ = ["scene_items", "step_images"]


def scene_items(placements: Iterable[Placement], catalog: Catalog | None = None) -> list:
    """One `RenderItem` per placement: the part's mesh at its pose, in its LDraw colour."""
    from .render import RenderItem

    catalog = catalog or default_catalog()
    return [
        RenderItem(catalog[p.part_id].mesh, p.pose.transform(), rgb(p.color)) for p in placements
    ]


def step_images(
    manual: Manual, renderer, catalog: Catalog | None = None, style: Style | None = None
) -> Iterator[np.ndarray]:
    """The manual image of each step: the ground-truth model after that step, drawn in
    ``style`` (default: plain; `legoeca.render.styles`).

    docs/reference/conventions.md §5. Drawn with `reuse=True`: the renderer keeps the last few
    frames, so an assembler that draws the shape before step k + 1 on the same renderer (that shape
    is step k's model) gets it without drawing it again, if the images are taken one at a time."""
    from .render.styles import PLAIN

    placed: list[Placement] = []
    for step in manual.steps:
        placed.extend(step.parts)
        items = scene_items(placed, catalog)
        yield renderer.render(items, manual.camera, reuse=True, style=style or PLAIN).color
