"""How heavy a run's HTML report is, and how fast it opens (`make perf`;
docs/notes/2026-12-bench-speed.md,
"The report").

For a run folder (``--run RUN``; default: a fresh 2-manual identity run in a temporary folder)
it draws the step pictures again (by ``--step-pictures``, default the benchmark's: browse) into
a copy of the run, timing them (CPU seconds per step),
writes the page, and loads it in headless Chromium (``benchmark.browser``): page bytes, the
pictures' bytes and count, the time to the load event and to every picture of the first screen,
the console's errors, and the time to apply the "with a fix" filter. No result depends on it.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmark.browser import find_chromium, load_page
from benchmark.html_report import report_runs
from benchmark.runfolder import REPORT, STEPS, load_run, run_manuals
from benchmark.step_choice import DEFAULT_RULE, RULES
from benchmark.steps import write_step_pictures

# tick "with a fix" and time the redraw (the change handler runs within the click)
FILTER = """(function () {
  var t = performance.now();
  document.querySelector('input[data-filter="fix"]').click();
  return String(performance.now() - t);
})()"""


def tiny_run(folder: Path) -> Path:
    out = folder / "run"
    subprocess.run(
        [
            sys.executable,
            "-c",
            "from benchmark.cli import main; main()",
            "run",
            "identity",
            "--manuals",
            "2",
            "--min-steps",
            "8",
            "--max-steps",
            "8",
            "--points-per-part",
            "100",
            "--pictures",
            "0",
            "--no-progress",
            "--out",
            str(out),
        ],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", type=Path, default=None, help="a run folder (default: a tiny run)")
    ap.add_argument("--workers", type=int, default=1, help="processes drawing the pictures")
    ap.add_argument("--step-pictures", choices=RULES, default=DEFAULT_RULE, help="which steps")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="perf-report-") as tmp:
        src = args.run or tiny_run(Path(tmp))
        run = Path(tmp) / "copy"
        shutil.copytree(src, run, ignore=shutil.ignore_patterns(STEPS, REPORT))
        loaded = load_run(run)
        manuals = run_manuals(loaded.config)
        steps = loaded.per_part.groupby(["manual", "step"]).ngroups
        c0, w0 = time.process_time(), time.perf_counter()
        write_step_pictures(
            run, loaded.per_part, manuals, loaded.config, args.workers, False, args.step_pictures
        )
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        pictures = (
            [p for p in (run / STEPS).rglob("*") if p.is_file()] if (run / STEPS).exists() else []
        )
        t0 = time.perf_counter()
        page = report_runs([run], run / REPORT, progress=False)
        build = time.perf_counter() - t0
        print(f"{len(manuals)} manuals, {steps} steps")
        mib = sum(p.stat().st_size for p in pictures) / 2**20
        print(
            f"pictures ({args.step_pictures}): {len(pictures)} files, {mib:.1f} MiB, "
            f"{wall:.1f} s wall"
            + (f", {cpu / steps:.3f} CPU s per step (this process)" if args.workers == 1 else "")
        )
        print(f"page: {page.stat().st_size / 1024:.0f} KiB, built in {build:.2f} s")
        if find_chromium() is None:
            print("chromium is not installed: no load time")
            return
        load = load_page(page, script=FILTER)
        f = load.facts
        print(
            f"chromium: DOMContentLoaded {f['domMs']:.0f} ms, load event {f['loadMs']:.0f} ms, "
            f"first screen's pictures in {f['settledMs']:.0f} ms; {f['steps']} step cards, "
            f"{f['images']} images in the DOM; 'with a fix' filter {float(f['script']):.0f} ms; "
            f"console errors: {len(load.errors)}"
        )


if __name__ == "__main__":
    main()
