"""The one per-process tool bundle of generation and the benchmark: catalog, renderer,
assembler, and the time spent per stage."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from .parts import Catalog, default_catalog
from .plugins import ASSEMBLERS, Kind, PluginEnv, build

#: What a trainer may open for itself (docs/reference/public-api.md).
__all__ = ["Tools", "open_tools"]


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
def closing(obj: Any) -> Iterator[Any]:
    """Yield ``obj`` and call its ``close()`` after, if it has one (renderers, plug-ins)."""
    try:
        yield obj
    finally:
        close = getattr(obj, "close", None)
        if close is not None:
            close()


def open_renderer(
    image_size: int,
    backend: str | None = None,
    renderer_factory: Callable[[int], Any] | None = None,
) -> contextlib.AbstractContextManager[Any]:
    """A square renderer of ``image_size`` pixels (or ``renderer_factory``'s), closed after."""
    if renderer_factory is not None:
        return closing(renderer_factory(image_size))
    from .render import Renderer

    return closing(Renderer(image_size, image_size, backend=backend))


@contextlib.contextmanager
def open_plugin(
    kind: Kind,
    spec: Any,
    image_size: int,
    options: Mapping[str, Any] | None = None,
    backend: str | None = None,
    renderer_factory: Callable[[int], Any] | None = None,
) -> Iterator[tuple[Any, PluginEnv]]:
    """A plug-in of ``kind`` (a spec, factory or instance, see :mod:`legoeca.plugins`) built
    with ``factory(env)`` on a renderer of its own of ``image_size`` pixels, the default
    catalog and its checked ``options``; yields it and its env, both closed after, the
    plug-in first. The one way an assembler or a corrector is built on its renderer."""
    with open_renderer(image_size, backend, renderer_factory) as renderer:
        env = PluginEnv(renderer, default_catalog(), image_size, dict(options or {}))
        with closing(build(kind, spec, env)) as built:
            yield built, env


@contextlib.contextmanager
def open_tools(
    image_size: int,
    assembler: Any = "default",
    backend: str | None = None,
    renderer_factory: Callable[[int], Any] | None = None,
    options: Mapping[str, Any] | None = None,
) -> Iterator[Tools]:
    """A renderer of ``image_size`` pixels and the assembler built on it (a spec, factory or
    instance, see :mod:`legoeca.plugins`, with its checked ``options``); both closed after,
    the assembler first."""
    with open_plugin(ASSEMBLERS, assembler, image_size, options, backend, renderer_factory) as (
        built,
        env,
    ):
        yield Tools(env.catalog, env.renderer, built, image_size)
