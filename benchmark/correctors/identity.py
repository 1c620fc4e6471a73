"""The ``identity`` corrector: changes nothing and calls every part correct (the no-op bound)."""

from __future__ import annotations

from .base import CorrectorEnv, Decision, StepView


class IdentityCorrector:
    """Keeps every assembler pose; its corrected row must equal the assembler row."""

    name = "identity"
    needs: frozenset[str] = frozenset()

    def __init__(self, env: CorrectorEnv | None = None) -> None:
        del env  # needs no tools

    def correct(self, view: StepView) -> list[Decision]:
        return [("correct", part.pose) for part in view.parts]
