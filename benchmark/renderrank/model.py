"""render-rank's model file: a LightGBM ranker saved as text, with its card beside it
(``NAME.txt`` and ``NAME.card.json``; docs/models/render-rank.md, "The shipped model").

The card records what the model was trained on and the decision margin chosen on the
development seeds; the corrector reads the margin from it unless ``-o margin=M`` is given.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmark.errors import BenchError
from legoeca import atomic

from .features import FEATURES

SHIPPED = Path(__file__).parent / "weights" / "render-rank.txt"
DEFAULT_MARGIN = 1.0  # a model without a card: move only on a clear win


@dataclass(frozen=True)
class RankModel:
    """A loaded ranker: its booster, the decision margin and its card."""

    booster: Any
    margin: float
    card: dict


def card_path(model: Path) -> Path:
    """The card that goes with a model file."""
    return model.with_name(model.stem + ".card.json")


def load_model(path: Path | str | None = None) -> RankModel:
    """The model at ``path`` (default: the shipped one) and its card's margin; a missing or
    unreadable file, or one trained on other features, is a one-line BenchError."""
    import lightgbm

    model = Path(path) if path is not None else SHIPPED
    if not model.is_file():
        raise BenchError(f"render-rank: model file {model} does not exist")
    try:
        booster = lightgbm.Booster(model_file=str(model))
    except Exception as exc:  # LightGBM raises its own error types
        raise BenchError(f"render-rank: {model} is not a LightGBM model ({exc})") from None
    card: dict = {}
    if card_path(model).is_file():
        card = json.loads(card_path(model).read_text())
    names = tuple(booster.feature_name())
    if names != FEATURES:
        raise BenchError(
            f"render-rank: {model} was trained on other features ({len(names)} columns, "
            f"this code has {len(FEATURES)})"
        )
    return RankModel(booster, float(card.get("margin", DEFAULT_MARGIN)), card)


def save_model(booster: Any, path: Path, card: dict) -> None:
    """Write the model file and its card (the card's keys sorted, for stable diffs)."""
    with atomic.writing(path, mkdir=True) as tmp:
        booster.save_model(str(tmp))
    write_card(path, card)


def write_card(model: Path, card: dict) -> None:
    """Replace a model's card (keys sorted, for stable diffs)."""
    atomic.write_text(card_path(model), json.dumps(card, indent=2, sort_keys=True) + "\n")
