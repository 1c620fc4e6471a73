"""The ``oracle`` corrector: reads the ground truth (the documented channel) and fixes every
part, so it bounds what any corrector can reach (component accuracy 1, CR 1, MPR 0)."""

from __future__ import annotations

from benchmark.errors import BenchError

from .base import CorrectorEnv, Decision, StepTruth, StepView


class OracleCorrector:
    """Returns the true status of each assembler pose and the matched ground-truth pose."""

    name = "oracle"
    needs: frozenset[str] = frozenset()
    wants_ground_truth = True

    def __init__(self, env: CorrectorEnv | None = None) -> None:
        del env

    def correct(self, view: StepView) -> list[Decision]:
        raise BenchError(
            "the oracle corrector needs ground truth; the harness must call correct_with_truth"
        )

    def correct_with_truth(self, view: StepView, truth: StepTruth) -> list[Decision]:
        return list(zip(truth.statuses, truth.poses, strict=True))
