"""The sandbox's wire format (docs/reference/seal.md): requests go to the child pickled, with the
catalog by name and a shape as its placements (rebuilt on the child's own catalog); answers
come back in the plain format of :mod:`benchmark.answers`, read with an unpickler that refuses
every global, so a corrector cannot run code in the harness."""

from __future__ import annotations

import io
import pickle
from typing import Any


def dump_request(request: tuple) -> bytes:
    """A request to the child (a view, and for the oracle its truth)."""
    buf = io.BytesIO()
    ViewPickler(buf, pickle.HIGHEST_PROTOCOL).dump(request)
    return buf.getvalue()


def load_request(data: bytes, catalog: Any) -> Any:
    """A request as the child reads it, on its own catalog."""
    return ChildUnpickler(io.BytesIO(data), catalog).load()


def dump_reply(kind: str, payload: Any) -> bytes:
    """A reply of the child: ("hello" | "ok" | "error", plain data)."""
    return pickle.dumps((kind, payload), pickle.HIGHEST_PROTOCOL)


def load_reply(data: bytes) -> tuple[str, Any]:
    """A reply as the harness reads it: plain data only (UnpicklingError otherwise)."""
    kind, payload = PlainUnpickler(io.BytesIO(data)).load()
    return kind, payload


class ViewPickler(pickle.Pickler):
    """Pickles requests; the catalog goes by name and a shape as its placements."""

    def persistent_id(self, obj: Any) -> str | None:
        from legoeca.parts import Catalog

        return "catalog" if isinstance(obj, Catalog) else None

    def reducer_override(self, obj: Any) -> Any:
        from legoeca.assembly import Assembly

        if type(obj) is Assembly:
            return _rebuild_shape, (list(obj.placements), obj.catalog)
        return NotImplemented


class PlainUnpickler(pickle.Unpickler):
    """Reads the child's answers: plain containers, strings and numbers; no global, ever."""

    def find_class(self, module: str, name: str) -> Any:
        raise pickle.UnpicklingError(f"refused {module}.{name}")

    def persistent_load(self, pid: Any) -> Any:
        raise pickle.UnpicklingError("refused a persistent id")


def _rebuild_shape(placements: list, catalog: Any) -> Any:
    """The child's copy of a shape: the same placements added the same way, on its catalog."""
    from legoeca.assembly import Assembly

    return Assembly.from_placements(placements, catalog, check=False)


class ChildUnpickler(pickle.Unpickler):
    """Reads requests in the child; the catalog name maps to the child's own catalog."""

    def __init__(self, file: Any, catalog: Any) -> None:
        super().__init__(file)
        self._catalog = catalog

    def persistent_load(self, pid: Any) -> Any:
        if pid != "catalog":
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")
        return self._catalog
