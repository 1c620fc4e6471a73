"""How many stored labels of a dataset the current matcher would change (not a test).

Usage: python perf/relabel_diff.py DIR

Reads every example of the dataset folder DIR, relabels its stored predicted poses against the
step's ground truth (from the stored manual) with `legoeca.labels.match_and_label`, and counts
the parts whose status, matched correct pose or truth index differ from the stored ones, the
examples and steps with any change, the examples whose `all_correct` mark flips, and the status
totals before and after. Only reads DIR.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from legoeca.assembly import STATUSES
from legoeca.labels import all_correct, match_and_label
from legoeca.parts import default_catalog
from legoeca.shards import open_dataset


@dataclass
class RelabelDiff:
    """Counts of stored labels against relabelled ones over a dataset."""

    examples: int = 0
    parts: int = 0
    status_changed: int = 0
    correct_pose_changed: int = 0
    truth_index_changed: int = 0
    examples_changed: int = 0
    steps_changed: int = 0
    all_correct_flipped: int = 0
    fewer_correct: int = 0  # examples where relabelling lost a correct part (must stay 0)
    before: Counter = field(default_factory=Counter)
    after: Counter = field(default_factory=Counter)
    transitions: Counter = field(default_factory=Counter)  # (old status, new status) when changed


def relabel_diff(folder: Path | str) -> RelabelDiff:
    """Relabel every example of the dataset at `folder` and count what differs."""
    cat = default_catalog()
    ds = open_dataset(folder)
    manuals = {e.index: e.manual for e in ds.manual_entries()}
    diff = RelabelDiff()
    changed_steps = set()
    for ex in ds.examples():
        truth = manuals[ex.manual_index].steps[ex.step].parts
        if tuple(p.part_id for p in truth) != ex.part_ids:
            raise ValueError(f"{ex.shard} row {ex.row}: parts differ from the stored manual")
        labels = match_and_label(cat, truth, ex.predicted)
        diff.examples += 1
        diff.parts += len(labels)
        changed = False
        for lab, status, correct, t in zip(
            labels, ex.statuses, ex.correct, ex.truth_index, strict=True
        ):
            diff.before[status] += 1
            diff.after[lab.status] += 1
            if lab.status != status:
                diff.status_changed += 1
                diff.transitions[(status, lab.status)] += 1
            diff.correct_pose_changed += lab.correct != correct
            diff.truth_index_changed += lab.truth_index != t
            changed |= lab.status != status or lab.correct != correct or lab.truth_index != t
        diff.all_correct_flipped += all_correct(labels) != ex.all_correct
        old_ok = ex.statuses.count("correct")
        diff.fewer_correct += sum(lab.status == "correct" for lab in labels) < old_ok
        if changed:
            diff.examples_changed += 1
            changed_steps.add((ex.manual_index, ex.step))
    diff.steps_changed = len(changed_steps)
    return diff


def report(diff: RelabelDiff) -> str:
    """The counts as printable lines."""
    lines = [
        f"examples {diff.examples}, parts {diff.parts}",
        f"parts with another status:       {diff.status_changed}",
        f"parts with another correct pose: {diff.correct_pose_changed}",
        f"parts with another truth index:  {diff.truth_index_changed}",
        f"examples with any change: {diff.examples_changed}; steps: {diff.steps_changed}",
        f"examples whose all_correct flips: {diff.all_correct_flipped}",
        f"examples that lost a correct part: {diff.fewer_correct}",
        "status       before    after   change",
    ]
    for s in STATUSES:
        b, a = diff.before[s], diff.after[s]
        lines.append(f"{s:<10} {b:>8} {a:>8} {a - b:>+8}")
    for (old, new), n in sorted(diff.transitions.items()):
        lines.append(f"  {old} -> {new}: {n}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a dataset folder written by legoeca generate")
    args = parser.parse_args()
    if not (args.folder / "manifest.json").exists():
        sys.exit(f"Error: {args.folder} has no manifest.json")
    print(report(relabel_diff(args.folder)))


if __name__ == "__main__":
    main()
