"""Seconds per manual of `legoeca-bench run` with identity and render-compare (`make perf`).

Runs a few generated test manuals (default generator settings, the default assembler, the
default 512 x 512 images) in one process, per corrector, and splits the time in two:

- everything but the Chamfer distance: the run itself, with one CD point per part;
- the Chamfer distance at the default 10,000 points per part, timed on the final shapes of
  that run (rebuilt from its per-part rows) twice: *before*, the scipy ``cKDTree`` computation
  the benchmark used until the tight-box tree (kept here as the baseline), and *after*,
  :func:`benchmark.chamfer.manual_chamfer`; both must give the same values.

The projection for the paper's 150 test manuals adds the two parts and divides by the cores
(manuals run in parallel); targets: 10 minutes with identity, 20 with render-compare. Per-step
times are scaled to the generator's mean manual length (27 steps) when the sample's manuals
are shorter, so a short sample does not flatter them. CPU seconds are printed too because wall
time suffers when other work shares the cores.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Mapping

import numpy as np
from scipy.spatial import cKDTree

from benchmark.chamfer import CD_NORMALISER_LDU, CD_SCALE, manual_chamfer, true_samples
from benchmark.config import BenchConfig
from benchmark.runner import run_benchmark
from benchmark.setwise import ManualResult
from benchmark.sources import generated_manuals
from legoeca.assembly import Assembly, Placement, Pose
from legoeca.manual import Manual, ManualConfig

TARGETS_S = {"identity": 10 * 60, "render-compare": 20 * 60}
PAPER_MANUALS = 150
POINTS_PER_PART = BenchConfig(corrector="identity").points_per_part


def scipy_manual_chamfer(
    truth: Assembly, shapes: Mapping[str, Assembly], points_per_part: int, seed: int
) -> dict[str, float]:
    """The baseline: the CD as the benchmark computed it with scipy (same definition)."""
    k = points_per_part
    gt, local = true_samples(truth, k, seed)
    scale = np.asarray(CD_NORMALISER_LDU)
    tree = {"balanced_tree": False, "compact_nodes": False, "leafsize": 64}
    out: dict[str, float] = {}
    for name, shape in shapes.items():
        predicted = shape.placements
        if not predicted or not truth.placements:
            out[name] = math.nan
            continue
        pred = np.concatenate(
            [
                pts @ p.pose.rotation().T + p.pose.translation_ldu()
                for pts, p in zip(local, predicted, strict=False)
            ]
        )
        same = np.array(
            [a.pose == b.pose for a, b in zip(truth.placements, predicted, strict=False)]
        )
        twin_gt = np.zeros(len(truth.placements), bool)
        twin_gt[: len(same)] = same
        for i in np.flatnonzero(same):
            pred[i * k : (i + 1) * k] = gt[i]
        pa, pb = gt.reshape(-1, 3) / scale, pred / scale
        ask_a, ask_b = ~np.repeat(twin_gt, k), ~np.repeat(same, k)
        d_ab, d_ba = np.zeros(len(pa)), np.zeros(len(pb))
        if ask_a.any():
            d_ab[ask_a] = cKDTree(pb, **tree).query(pa[ask_a], k=1)[0]
        if ask_b.any():
            d_ba[ask_b] = cKDTree(pa, **tree).query(pb[ask_b], k=1)[0]
        out[name] = float((np.mean(d_ab**2) + np.mean(d_ba**2)) * CD_SCALE)
    return out


def final_shapes(manual: Manual, result: ManualResult) -> tuple[Assembly, dict[str, Assembly]]:
    """The true model and the two chains' final shapes, from a result's per-part rows."""

    def chain(who: str) -> Assembly:
        placed = [
            Placement(
                r["part_id"],
                Pose(r[f"{who}_x"], r[f"{who}_y"], r[f"{who}_z"], r[f"{who}_yaw"]),
                r["color"],
            )
            for r in result.rows
        ]
        return Assembly.from_placements(placed, check=False)

    truth = Assembly.from_placements(manual.placements, check=False)
    return truth, {"assembler": chain("alone"), "corrected": chain("cor")}


def time_cd(fn, truth: Assembly, shapes: dict[str, Assembly], seed: int) -> tuple[float, dict]:
    """(CPU seconds, values) of one CD implementation on one manual's shapes."""
    c0 = time.process_time()
    values = fn(truth, shapes, POINTS_PER_PART, seed)
    return time.process_time() - c0, values


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--manuals", type=int, default=3, help="manuals per corrector")
    parser.add_argument("--seed", type=int, default=100, help="seed of the generated manuals")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    manuals = generated_manuals(args.manuals, args.seed)
    steps = sum(len(m.steps) for m in manuals) / len(manuals)
    # per step, times the generator's mean manual length, so a short sample does not flatter
    scale = max(ManualConfig().mean_steps / steps, 1.0)
    print(f"{len(manuals)} manuals, {steps:.1f} steps each on average, {cores} cores")
    tiny = Assembly.from_placements(manuals[0].placements[:1], check=False)
    manual_chamfer(tiny, {"x": tiny}, 10, 0)  # compile the tree once, outside the timings
    for corrector in ("identity", "render-compare"):
        config = BenchConfig(corrector=corrector, points_per_part=1)
        t0 = time.perf_counter()
        results = run_benchmark(manuals, config, progress=False)
        rest_wall = (time.perf_counter() - t0) / len(manuals)
        rest_cpu = sum(r.cpu_seconds for r in results) / len(manuals)
        before = after = 0.0
        same = True
        for manual, result in zip(manuals, results, strict=True):
            truth, shapes = final_shapes(manual, result)
            t_old, old = time_cd(scipy_manual_chamfer, truth, shapes, config.seed)
            t_new, new = time_cd(manual_chamfer, truth, shapes, config.seed)
            before, after = before + t_old / len(manuals), after + t_new / len(manuals)
            same = same and old == new
        print(
            f"{corrector:<15} rest {rest_wall:5.1f} s/manual wall ({rest_cpu:5.1f} CPU); "
            f"CD {before:5.1f} s/manual CPU before, {after:5.1f} after "
            f"({before / after:.1f}x, values {'identical' if same else 'DIFFERENT'})"
        )
        for label, cd in (("before", before), ("after", after)):
            projected = PAPER_MANUALS * (rest_wall + cd) * scale / cores
            from_cpu = PAPER_MANUALS * (rest_cpu + cd) * scale / cores
            verdict = "within" if projected <= TARGETS_S[corrector] else "OVER"
            print(
                f"  projection {label:<6}, {PAPER_MANUALS} manuals on {cores} cores: "
                f"{projected / 60:5.1f} min ({from_cpu / 60:5.1f} min from CPU time), "
                f"{verdict} the {TARGETS_S[corrector] // 60} min target"
            )


if __name__ == "__main__":
    main()
