"""`--step-pictures`: the browse rule draws every step where something went wrong or changed
and a seed-derived sample of the rest, deterministically; `none` draws no folder and the
report still builds; `all` draws every step as before, and browse's palette renders hold the
same pixels; an old run folder (steps.json version 1, no recorded rule) still reports as it
was drawn."""

from __future__ import annotations

import io
import json
import re
import shutil
from urllib.parse import unquote

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from PIL import Image

from benchmark.browser import find_chromium, load_page
from benchmark.cli import main
from benchmark.metrics import read_per_part
from benchmark.runfolder import REPORT, STEPS
from benchmark.setwise import manual_noises
from benchmark.step_choice import SAMPLE_ONE_IN, chosen_steps, eventful_steps, rule_note
from benchmark.steps import INDEX, KINDS, step_file
from legoeca.seeds import picture_sampled

RUN = [
    *("--manuals", "2", "--min-steps", "4", "--max-steps", "4", "--seed", "3"),
    *("--image-size", "64", "--points-per-part", "10", "--pictures", "0"),
    *("--isolation", "in-process", "--no-progress"),
]


def bench(out, *extra: str) -> None:
    r = CliRunner().invoke(main, ["run", "random", "--out", str(out), *RUN, *extra])
    assert r.exit_code == 0, r.output


def report(run, *extra: str) -> None:
    r = CliRunner().invoke(main, ["report", str(run), "--no-progress", *extra])
    assert r.exit_code == 0, r.output


def page_data(run) -> dict:
    return json.loads(re.search(r'id="report-data">(.*?)</script>', (run / REPORT).read_text())[1])


def drawn_files(run) -> dict[str, bytes]:
    return {
        str(p.relative_to(run / STEPS)): p.read_bytes()
        for p in (run / STEPS).rglob("*")
        if p.is_file() and p.name != INDEX
    }


def rows(manual: str, step: int, statuses: list[tuple[str, str, str]]) -> list[dict]:
    """per_part rows of one step: (asm_status, pred_status, cor_status) per part."""
    return [
        {
            "manual": manual,
            "step": step,
            "part": i,
            "asm_status": a,
            "pred_status": p,
            "cor_status": c,
            "asm_correct": int(a == "correct"),
            "cor_correct": int(c == "correct"),
        }
        for i, (a, p, c) in enumerate(statuses)
    ]


OK = ("correct", "correct", "correct")


def test_browse_draws_every_eventful_step_and_a_seeded_sample():
    events = {
        1: [OK, ("position", "position", "correct")],  # a fix
        2: [("correct", "correct", "rotation")],  # a break
        3: [("both", "both", "both")],  # still wrong, claimed right
        4: [("correct", "position", "correct")],  # a wrong claim only
    }
    records = [r for k, parts in events.items() for r in rows("101", k, parts)]
    records += [r for k in range(5, 400) for r in rows("101", k, [OK, OK])]
    records += [r for k in range(300) for r in rows("202", k, [OK])]
    df = pd.DataFrame.from_records(records)
    assert eventful_steps(df) == {("101", k) for k in events}
    got = chosen_steps(df, "browse", 7)
    assert got == chosen_steps(df.sample(frac=1.0, random_state=0), "browse", 7)  # row order
    quiet = [("101", k) for k in range(5, 400)] + [("202", k) for k in range(300)]
    for m, k in quiet:
        assert (k in got[m]) == picture_sampled(7, int(m), k, SAMPLE_ONE_IN)
    assert set(events) <= set(got["101"])
    share = sum(len(v) for v in got.values()) / (len(quiet) + len(events))
    assert 0.05 < share < 0.16  # about 1 in 10 of the quiet steps
    assert chosen_steps(df, "browse", 8) != got  # the sample follows the run seed
    assert chosen_steps(df, "all", 7) == {"101": list(range(1, 400)), "202": list(range(300))}
    assert chosen_steps(df, "none", 7) == {"101": [], "202": []}
    with pytest.raises(ValueError, match="rule"):
        chosen_steps(df, "some", 7)


@pytest.fixture(scope="module")
def browse_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pictures") / "browse"
    bench(out)  # the default rule
    return out


def test_browse_run_draws_exactly_the_chosen_steps(browse_run):
    out = browse_run
    df = read_per_part(out / "per_part.csv")
    config = json.loads((out / "results.json").read_text())["config"]
    assert config["step_pictures"] == "browse"
    chosen = chosen_steps(df, "browse", 3)
    index = json.loads((out / STEPS / INDEX).read_text())
    assert index["rule"] == "browse" and index["thumb"] == 64
    data = page_data(out)
    assert data["runs"][0]["rule"] == "browse"
    for s in data["steps"]:
        m, k = s["m"], s["k"]
        drawn = k in chosen[m]
        same = index["boxes"][m][k].get("same", {}) if drawn else {}
        for kind in KINDS:  # a picture equal to another of its step is not written
            assert (out / STEPS / step_file(m, k, kind)).is_file() == (drawn and kind not in same)
        assert s["runs"][0]["same"] == same
        assert (index["boxes"][m][k] is not None) == drawn
        assert s["runs"][0]["pic"] == drawn and s["from"] == (0 if drawn else None)
    eventful = {k for m, k in eventful_steps(df)}
    assert eventful and eventful <= {s["k"] for s in data["steps"] if s["runs"][0]["pic"]}
    assert "step pictures browse" in (out / REPORT).read_text()
    assert not all(s["runs"][0]["pic"] for s in data["steps"])  # seed 3: two quiet steps
    assert "--step-pictures all" in data["runs"][0]["note"]


@pytest.mark.slow
@pytest.mark.skipif(
    find_chromium() is None, reason="chromium is not installed: make system-deps (apt chromium)"
)
def test_browse_report_in_headless_chromium(browse_run):
    """Steps not drawn show the note and no broken image; no console error."""
    load = load_page(browse_run / REPORT)
    assert load.errors == []
    data = page_data(browse_run)
    drawn = sum(s["runs"][0]["pic"] for s in data["steps"])
    assert load.facts["steps"] == len(data["steps"]) and load.facts["images"] == 4 * drawn
    assert load.dom.count('class="nopic"') == len(data["steps"]) - drawn
    sources = re.findall(r'<img src="([^"]+)"', load.dom)  # pictures stored once still show
    assert len(sources) == 4 * drawn
    assert all((browse_run / unquote(u)).is_file() for u in sources), sources
    assert any(u.endswith("-manual.png") for u in sources[1::4])  # a clean noisy copy


def pixels(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def test_all_draws_every_step_and_browse_renders_are_lossless(browse_run, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(browse_run, copy)
    browse = drawn_files(copy)
    report(copy, "--step-pictures", "all")
    index = json.loads((copy / STEPS / INDEX).read_text())
    assert index["rule"] == "all"
    assert index["encoding"] == {"quality": 60, "palette": False, "share": False}
    data = page_data(copy)
    assert all(s["runs"][0]["pic"] for s in data["steps"])
    every = drawn_files(copy)
    assert len(every) == 4 * len(data["steps"])
    browse_index = json.loads((browse_run / STEPS / INDEX).read_text())
    config = json.loads((copy / "results.json").read_text())["config"]
    ids = sorted(browse_index["boxes"])
    noises = manual_noises(config["noise"], config["seed"], [int(m) for m in ids])
    clean = {m: n.sigma_max == 0 for m, n in zip(ids, noises, strict=True)}
    assert sorted(clean.values()) == [False, True]  # 2 manuals: one clean, one drowned
    kept = 0
    for m, per_step in browse_index["boxes"].items():  # left out exactly where pixels match
        for k, found in enumerate(per_step):
            if found is None:
                continue
            same = found.get("same", {})
            assert ("noisy" in same) == clean[m]  # a clean manual's noisy copy is its image
            renders = [pixels(every[step_file(m, k, kind)]) for kind in ("cor", "asm")]
            assert ("cor" in same) == np.array_equal(*renders), (m, k)  # both PNGs in `all`
            kept += "cor" in same
    assert kept  # the random corrector left some step as the assembler made it
    for name, b in browse.items():  # both at 64 px: browse's palette PNGs hold the same pixels
        if name.endswith(".png"):
            assert Image.open(io.BytesIO(b)).mode == "P"
            assert np.array_equal(pixels(b), pixels(every[name])), name
        else:  # the noisy copy: the same picture at a lower JPEG quality
            assert pixels(b).shape == pixels(every[name]).shape
    # asked again without a rule: what is drawn is kept
    report(copy)
    assert json.loads((copy / STEPS / INDEX).read_text()) == index


def test_none_draws_no_folder_and_the_report_builds(tmp_path):
    out = tmp_path / "none"
    bench(out, "--step-pictures", "none")
    assert not (out / STEPS).exists()
    assert json.loads((out / "results.json").read_text())["config"]["step_pictures"] == "none"
    data = page_data(out)
    assert data["steps"] and all(not s["runs"][0]["pic"] for s in data["steps"])
    assert all(s["from"] is None for s in data["steps"])
    assert data["runs"][0]["note"] == rule_note("none")
    report(out)  # the recorded rule: still nothing drawn
    assert not (out / STEPS).exists()
    report(out, "--step-pictures", "browse")
    assert json.loads((out / STEPS / INDEX).read_text())["rule"] == "browse"


def test_an_old_run_folder_still_reports(browse_run, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(browse_run, old)
    report(old, "--step-pictures", "all")
    index = json.loads((old / STEPS / INDEX).read_text())
    index["version"] = 1  # as written before the rules: no rule, every step drawn
    del index["rule"]
    (old / STEPS / INDEX).write_text(json.dumps(index))
    results = json.loads((old / "results.json").read_text())
    del results["config"]["step_pictures"]
    (old / "results.json").write_text(json.dumps(results))
    before = drawn_files(old)
    report(old)
    assert json.loads((old / STEPS / INDEX).read_text()) == index  # kept, not drawn again
    assert drawn_files(old) == before
    data = page_data(old)
    assert data["runs"][0]["rule"] == "all" and all(s["runs"][0]["pic"] for s in data["steps"])
    shutil.rmtree(old / STEPS)  # missing, and no rule recorded: drawn by the default
    report(old)
    assert json.loads((old / STEPS / INDEX).read_text())["rule"] == "browse"
