"""SCANet's declared options (docs/models/scanet.md): the corrector's, and those its trainer's steps
share. A leaf that both the plug-in declarations (`plugin`) and the corrector (`corrector`)
read, so neither imports the other; no torch."""

from __future__ import annotations

from pathlib import Path

from legoeca.plugins import Option

from .policy import POLICIES

DEVICE = Option(
    "device", default="auto", choices=("auto", "cpu", "cuda"), help="where the network runs"
)
PRECISION = Option(
    "precision", default="fp32", choices=("fp32", "bf16"), help="fp32, or bf16 autocast"
)
CACHE = Option("cache", Path, help="prepared-example cache folder (default: DATA/scanet-cache/TAG)")
CONFIG = Option(
    "config",
    default="small",
    help="small, paper, tiny (a smoke test), an ablation (docs/models/scanet.md) or a JSON file",
)

#: The corrector's options (`legoeca-bench run scanet -o KEY=VALUE`).
CORRECTOR_OPTIONS = (
    Option("checkpoint", str, help="trained model RUN/best.pt (default: the shipped weights)"),
    Option(
        "policy",
        default="paper",
        choices=tuple(POLICIES),
        help="the correction policy (default: the card's with the shipped weights)",
    ),
    Option(
        "threshold",
        float,
        bounds=(0.0, 1.0),
        help="call a part wrong only when P(not correct) >= this (default: off, the argmax)",
    ),
    DEVICE,
    PRECISION,
)
