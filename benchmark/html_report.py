"""The HTML report of one or several benchmark runs (docs/guide/benchmark.md, "Report").

One static page, built only from each run folder's own files (read and checked by
:mod:`benchmark.runfolder`: results.json, per_part.csv, per_manual.csv, and the step
thumbnails of :mod:`benchmark.steps`): Table 1, the confusion matrix, the sortable per-manual
table and every step, browsable and filtered, with each part's status before and after
correction marked on the pictures where the run's rule drew them (:mod:`benchmark.step_choice`;
a step not drawn says so). CSS and JavaScript are inline, the thumbnails are files
beside the page loaded lazily, and nothing is fetched from a network, so the page opens
offline. Several runs are compared side by side only when they ran on the same manuals with
the same seed and the same track (:func:`benchmark.runfolder.check_comparable`).
"""

from __future__ import annotations

import html
import json
import os
import urllib.parse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.errors import BenchError
from benchmark.metrics import STATUSES, confusion
from benchmark.report import STATUS_LABELS, TABLE_COLUMNS
from benchmark.runfolder import STEPS, Run, load_runs, run_manuals, setting
from benchmark.step_choice import rule_note
from benchmark.steps import KINDS, ensure_step_pictures
from legoeca import atomic

STEPS_PER_PAGE = 25
_CODES = {"correct": "c", "position": "p", "rotation": "r", "both": "b"}


def with_pictures(
    run: Run,
    manuals_of: Callable[[], list] | None = None,
    workers: int = 1,
    progress: bool = True,
    rule: str | None = None,
) -> Run:
    """The run with its step pictures, drawn first if they are missing, stale or drawn by
    another ``rule`` than asked (from ``manuals_of()``, default: the manuals rebuilt from
    results.json; :func:`benchmark.steps.ensure_step_pictures`)."""
    run.index = ensure_step_pictures(
        run.folder,
        run.per_part,
        manuals_of or (lambda: run_manuals(run.config, workers)),
        run.config,
        workers,
        progress,
        rule,
    )
    return run


def report_runs(
    folders: list[Path],
    out: Path,
    manuals_of: Callable[[], list] | None = None,
    workers: int = 1,
    progress: bool = True,
    rule: str | None = None,
) -> Path:
    """Read the run folders, refuse runs that cannot be compared (before drawing anything),
    draw what pictures are missing (by ``rule``, see :func:`with_pictures`) and write the
    page at ``out``."""
    runs = load_runs(folders)
    for run in runs:
        with_pictures(run, manuals_of, workers, progress, rule)
    out = Path(out)
    atomic.write_text(out, build_page(runs, out), mkdir=True)
    return out


# --------------------------------------------------------------------------- the page


def _number(value: object, mult: float) -> str:
    """One Table 1 cell: the exact results.json value in data-value, two decimals shown."""
    if value is None:
        return '<td class="num" data-value="">-</td>'
    return f'<td class="num" data-value="{json.dumps(value)}">{float(value) * mult:.2f}</td>'


def table1(runs: list[Run]) -> str:
    """Table 1: the assembler row (once if every run agrees on it), then one row per run."""
    head = "".join(f"<th>{h}</th>" for h, _, _ in TABLE_COLUMNS)
    rows = []
    asm0 = runs[0].results["metrics"]["assembler"]
    for i, run in enumerate(runs):
        m = run.results["metrics"]
        if i == 0 or m["assembler"] != asm0:
            name = "Assembler" if i == 0 else f"Assembler ({html.escape(run.label)})"
            rows.append(_metric_row(name, m["assembler"], "assembler", i))
        rows.append(_metric_row(f"+ {html.escape(run.label)}", m["corrected"], "corrected", i))
    return (
        '<table id="table1"><thead><tr><th>Method</th>'
        + head
        + "</tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table>"
    )


def _metric_row(name: str, m: dict, row: str, run: int) -> str:
    cells = "".join(_number(m.get(k), mult) for _, k, mult in TABLE_COLUMNS)
    return f'<tr data-row="{row}" data-run="{run}"><th>{name}</th>{cells}</tr>'


def confusion_table(run: Run, i: int) -> str:
    """The status confusion matrix (figure 8) as a table, cells shaded by row share."""
    conf = confusion(run.per_part).to_numpy()
    totals = conf.sum(axis=1)
    head = "".join(f"<th>{STATUS_LABELS[s]}</th>" for s in STATUSES)
    body = []
    for r, s in enumerate(STATUSES):
        cells = []
        for c in range(len(STATUSES)):
            share = conf[r, c] / totals[r] if totals[r] else 0.0
            cells.append(
                f'<td class="num" style="background:rgba(40,110,200,{share:.2f})" '
                f'data-value="{int(conf[r, c])}">{int(conf[r, c]):,}<br>'
                f"<small>{share:.1%}</small></td>"
            )
        body.append(f"<tr><th>{STATUS_LABELS[s]} <small>(n={int(totals[r]):,})</small></th>")
        body[-1] += "".join(cells) + "</tr>"
    return (
        f'<figure class="conf"><figcaption>{html.escape(run.label)}</figcaption>'
        f'<table class="confusion" data-run="{i}"><thead><tr><th>true \\ predicted</th>{head}'
        f"</tr></thead><tbody>{''.join(body)}</tbody></table></figure>"
    )


_MANUAL_COLUMNS = (
    ("steps", "steps", 1.0, 0),
    ("parts", "parts", 1.0, 0),
    ("noise_sigma", "noise σ", 1.0, 0),
    ("asm_component_acc", "assembler comp. %", 100.0, 2),
    ("cor_component_acc", "corrected comp. %", 100.0, 2),
    ("asm_step_acc", "assembler step %", 100.0, 2),
    ("cor_step_acc", "corrected step %", 100.0, 2),
    ("asm_cd", "assembler CD", 1.0, 2),
    ("cor_cd", "corrected CD", 1.0, 2),
    ("cpu_seconds", "CPU s", 1.0, 1),
)


def manual_table(runs: list[Run]) -> str:
    """Per manual (per_manual.csv): one run's columns, or the assembler's and each run's
    corrected columns side by side; click a header to sort, a row to see its steps."""
    shared = {"steps", "parts", "noise_sigma", "asm_component_acc", "asm_step_acc", "asm_cd"}
    cols: list[tuple[int, str, str, float, int]] = []
    for i, run in enumerate(runs):
        for key, title, mult, digits in _MANUAL_COLUMNS:
            if key not in run.per_manual.columns or (i > 0 and key in shared):
                continue
            name = title if len(runs) == 1 or key in shared else f"{title}: {run.label}"
            cols.append((i, key, name, mult, digits))
    tables = [r.per_manual.set_index("manual") for r in runs]
    head = '<th data-type="text">manual</th>' + "".join(
        f"<th>{html.escape(c[2])}</th>" for c in cols
    )
    body = []
    for manual in tables[0].index:
        cells = [f'<td data-value="{html.escape(manual)}">{html.escape(manual)}</td>']
        for i, key, _, mult, digits in cols:
            value = tables[i].at[manual, key] if manual in tables[i].index else np.nan
            if pd.isna(value):
                cells.append('<td class="num" data-value="">-</td>')
            else:
                v = float(value)
                cells.append(f'<td class="num" data-value="{v!r}">{v * mult:.{digits}f}</td>')
        body.append(f'<tr data-manual="{html.escape(manual)}">{"".join(cells)}</tr>')
    return (
        f'<table id="manuals" class="sortable"><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table>"
    )


def steps_data(runs: list[Run], out_dir: Path) -> dict:
    """What the step browser draws from: per step its parts and, per run, the statuses before
    and after correction, the corrector's claim, validity, whether the run drew the step's
    pictures (``pic``) and the boxes on each picture; ``from``: the first run that drew the
    step (its manual image and noisy copy are shown), ``None`` when none did."""
    from legoeca.colors import LDRAW_COLORS

    frames = [
        r.per_part.sort_values(["manual", "step", "part"], kind="stable").groupby(
            ["manual", "step"], sort=False
        )
        for r in runs
    ]
    groups = [dict(iter(f)) for f in frames]
    order = sorted(groups[0], key=lambda mk: (_manual_key(mk[0]), int(mk[1])))
    steps = []
    for m, k in order:
        base = groups[0][(m, k)]
        drew = [_boxes(r, m, k) for r in runs]
        first = next((j for j, b in enumerate(drew) if b is not None), None)
        entry = {
            "m": str(m),
            "k": int(k),
            "parts": [
                [int(p), str(pid), LDRAW_COLORS.get(int(c), ("?", "#888888"))[1]]
                for p, pid, c in zip(base["part"], base["part_id"], base["color"], strict=True)
            ],
            "from": first,
            "box": None if first is None else drew[first]["manual"],
            "runs": [],
        }
        for g, found in zip(groups, drew, strict=True):
            rows = g[(m, k)]
            entry["runs"].append(
                {
                    "asm": "".join(_CODES[s] for s in rows["asm_status"]),
                    "cor": "".join(_CODES[s] for s in rows["cor_status"]),
                    "pred": "".join(_CODES[s] for s in rows["pred_status"]),
                    "valid": "".join(str(int(v)) for v in rows.get("cor_valid", [1] * len(rows))),
                    "pic": found is not None,
                    "asmBox": None if found is None else found["asm"],
                    "corBox": None if found is None else found["cor"],
                    "same": {} if found is None else found.get("same", {}),
                }
            )
        steps.append(entry)
    return {
        "runs": [
            {
                "label": r.label,
                "dir": _href(r.folder / STEPS, out_dir),
                "rule": r.index["rule"],
                "note": rule_note(r.index["rule"]),
            }
            for r in runs
        ],
        "files": KINDS,
        "thumb": max([int(r.index["thumb"]) for r in runs] + [1]),
        "perPage": STEPS_PER_PAGE,
        "steps": steps,
    }


def _manual_key(m: str) -> tuple:
    return (0, int(m), "") if str(m).isdigit() else (1, 0, str(m))


def _boxes(run: Run, manual: str, step: int) -> dict | None:
    """The boxes of one step's pictures in ``run`` by kind; ``None``: its rule did not draw
    the step. A step the index does not know is a stale folder (BenchError)."""
    if run.index["rule"] == "none":
        return None
    per_manual = run.index["boxes"].get(str(manual))
    if per_manual is None or step >= len(per_manual):
        raise BenchError(
            f"{run.folder / STEPS}: no pictures of manual {manual} step {step} "
            "(delete the folder to draw it again)"
        )
    return per_manual[step]


def _href(path: Path, out_dir: Path) -> str:
    rel = os.path.relpath(Path(path).resolve(), Path(out_dir).resolve())
    return urllib.parse.quote(rel.replace(os.sep, "/"))


def _summary(runs: list[Run]) -> str:
    cfg = runs[0].config
    git = runs[0].results.get("git") or {}
    commit = (git.get("commit") or "unknown")[:12] + (" (dirty)" if git.get("dirty") else "")
    items = [
        f"{cfg.get('manuals')} manuals, {cfg.get('steps')} steps, {cfg.get('parts')} parts",
        f"track {setting(cfg, 'track')}",
        f"seed {cfg.get('seed')}",
        f"noise {cfg.get('noise')}",
        f"corrector view {cfg.get('corrector_view')}",
        f"assembler {cfg.get('assembler')}",
        f"images {cfg.get('image_size')} px",
        "step pictures " + ", ".join(sorted({str(r.index.get("rule")) for r in runs})),
        f"git {commit}",
    ]
    text = " · ".join(html.escape(str(i)) for i in items)
    notes = [
        f'<p class="warn">{html.escape(r.label)} read the ground truth (oracle channel): an '
        "upper bound, not a result.</p>"
        for r in runs
        if r.config.get("ground_truth_used")
    ]
    return f'<p class="sub">{text}</p>' + "".join(notes)


def build_page(runs: list[Run], out: Path) -> str:
    """The whole page for ``runs`` (already checked comparable), to be written at ``out``."""
    names = ", ".join(r.label for r in runs)
    title = f"legoeca-bench report: {names}"
    data = json.dumps(steps_data(runs, out.parent), separators=(",", ":"))
    data = data.replace("</", "<\\/")  # keep the JSON inside its script element
    filters = [
        ("fix", "with a fix"),
        ("brk", "with a break"),
        ("still", "still wrong"),
    ]
    if len(runs) > 1:
        filters.append(("differ", "runs disagree"))
    boxes = "".join(
        f'<label><input type="checkbox" data-filter="{k}"> {t}</label>' for k, t in filters
    )
    return _PAGE.format(
        title=html.escape(title),
        summary=_summary(runs),
        table1=table1(runs),
        confusion="".join(confusion_table(r, i) for i, r in enumerate(runs)),
        manuals=manual_table(runs),
        filters=boxes,
        data=data,
        css=_asset("report.css"),
        js=_asset("report.js"),
    )


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title><style>{css}</style></head>
<body>
<header><h1>{title}</h1>{summary}
<nav><a href="#t1">Table 1</a> · <a href="#conf">Confusion</a> · <a href="#per-manual">Per
manual</a> · <a href="#steps">Steps</a></nav></header>
<div class="top"><section id="t1"><h2>Table 1</h2>{table1}
<p class="note">Fractions are shown x 100; CD x 1e5 as in results.json. Each cell's exact value
is in its <code>data-value</code>.</p></section>
<section id="conf"><h2>Status confusion</h2><p class="note">Rows: true status of the assembler's
pose; columns: the status the corrector predicted; shading: share of the row.</p>
<div class="confs">{confusion}</div></section></div>
<section id="per-manual"><h2>Per manual</h2><p class="note">Click a header to sort; click a row
to browse that manual's steps.</p>{manuals}</section>
<section id="steps"><h2>Steps</h2>
<div class="controls">Show steps: {filters}
<label>manual <select id="manual-select"><option value="">all</option></select></label>
<span id="count"></span> <button id="prev">&larr; previous</button>
<button id="next">next &rarr;</button></div>
<p class="legend"><span class="k ok">correct</span> <span class="k bad">wrong</span>
<span class="k fix">fixed</span> <span class="k brk">broken</span>
<span class="k still">still wrong</span> <span class="k truth">true place</span></p>
<noscript><p class="warn">The step browser needs JavaScript; the tables above do not.</p>
</noscript><div id="step-list"></div></section>
<script type="application/json" id="report-data">{data}</script>
<script>{js}</script>
</body></html>
"""


def _asset(name: str) -> str:
    """The inline CSS or JavaScript of the page (benchmark/report_assets/)."""
    return (Path(__file__).parent / "report_assets" / name).read_text()
