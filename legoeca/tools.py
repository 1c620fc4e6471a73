"""The one per-process tool bundle of generation and the benchmark: catalog, renderer,
assembler, and the time spent per stage."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

from .parts import Catalog, default_catalog
from .plugins import ASSEMBLERS, PluginEnv, build


@dataclass
class Tools:
    """What one process needs to run steps: the catalog, a renderer sized like the manual
    images, the assembler, and seconds spent per stage (``timed``)."""

    catalog: Catalog
    renderer: Any
    assembler: Any
    image_size: int
    timings: dict[str, float] = field(default_factory=dict)

    @contextlib.contextmanager
    def timed(self, key: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.timings[key] = self.timings.get(key, 0.0) + time.perf_counter() - t0


@contextlib.contextmanager
def open_tools(
    image_size: int,
    assembler: Any = "default",
    backend: str | None = None,
    renderer_factory: Callable[[int], Any] | None = None,
) -> Iterator[Tools]:
    """A renderer of ``image_size`` pixels and the assembler built on it (a spec, factory or
    instance, see :mod:`legoeca.plugins`); both closed after, the assembler first."""
    if renderer_factory is None:
        from .render import Renderer

        renderer = Renderer(image_size, image_size, backend=backend)
    else:
        renderer = renderer_factory(image_size)
    catalog = default_catalog()
    try:
        built = build(ASSEMBLERS, assembler, PluginEnv(renderer, catalog, image_size))
        try:
            yield Tools(catalog, renderer, built, image_size)
        finally:
            close_assembler = getattr(built, "close", None)
            if close_assembler is not None:
                close_assembler()
    finally:
        close = getattr(renderer, "close", None)
        if close is not None:
            close()
