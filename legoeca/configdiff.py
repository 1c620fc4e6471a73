"""Which keys of two configs differ: the one comparison behind every "made with another
config (KEYS differ)" message (resuming a dataset, merging parts, resuming SCANet training)."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

__all__ = ["differing_keys"]


def differing_keys(
    a: Mapping[str, Any], b: Mapping[str, Any], ignore: Collection[str] = ()
) -> list[str]:
    """The sorted keys, outside ``ignore``, whose values differ (a key missing on one side
    reads as ``None``, so a newer key at its ``None`` default matches an older config)."""
    keys = (set(a) | set(b)) - set(ignore)
    return sorted(k for k in keys if a.get(k) != b.get(k))
