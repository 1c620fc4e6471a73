"""`legoeca-bench report`: the page's numbers equal results.json's, the step pictures are the
very images of the run, runs on other manuals, seeds or tracks are refused in one line, and the
page loads in headless Chromium with its tables and pictures and no console error."""

from __future__ import annotations

import json
import re
import shutil
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from benchmark.browser import find_chromium, load_page
from benchmark.cli import main
from benchmark.config import BenchConfig
from benchmark.metrics import confusion, read_per_part
from benchmark.runfolder import REPORT, STEPS
from benchmark.runner import run_benchmark, run_metrics
from benchmark.setwise import manual_noises
from benchmark.sources import generated_manuals, manual_id
from benchmark.steps import INDEX, step_file, step_frames
from legoeca.manual import ManualConfig
from legoeca.render import Renderer

RUN = [
    "--manuals",
    "1",
    "--min-steps",
    "3",
    "--max-steps",
    "3",
    "--image-size",
    "192",
    "--points-per-part",
    "20",
    "--pictures",
    "0",
    "--isolation",
    "in-process",
    "--no-progress",
]


def bench(out, corrector: str, seed: int = 1, *extra: str) -> None:
    args = ["run", corrector, "--out", str(out), "--seed", str(seed), *RUN, *extra]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    assert f"wrote {out / REPORT}" in r.output


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    bench(root / "identity", "identity", 1, "--step-pictures", "all")  # every step drawn
    bench(root / "random", "random", 1, "--step-pictures", "all")
    return root


class Cells(HTMLParser):
    """data-value of every cell of one table, by row."""

    def __init__(self, table_id: str) -> None:
        super().__init__()
        self.table_id, self.inside, self.rows = table_id, False, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.inside = a.get("id") == self.table_id
        elif self.inside and tag == "tr":
            self.rows.append({"attrs": a, "values": []})
        elif self.inside and tag == "td":
            self.rows[-1]["values"].append(a["data-value"])

    def handle_endtag(self, tag):
        if tag == "table":
            self.inside = False


def cells(page: str, table_id: str) -> list[dict]:
    parser = Cells(table_id)
    parser.feed(page)
    return [r for r in parser.rows if r["values"]]


@pytest.mark.slow
def test_report_numbers_equal_results_json(runs):
    out = runs / "random"
    page = (out / REPORT).read_text()
    results = json.loads((out / "results.json").read_text())
    keys = ("component_acc", "step_acc", "mtc", "cr", "mpr", "cd")
    rows = cells(page, "table1")
    assert [r["attrs"]["data-row"] for r in rows] == ["assembler", "corrected"]
    for r in rows:
        want = results["metrics"][r["attrs"]["data-row"]]
        got = [None if v == "" else json.loads(v) for v in r["values"]]
        assert got == [want[k] for k in keys]
    per_manual = pd.read_csv(out / "per_manual.csv", dtype={"manual": str})
    row = cells(page, "manuals")[0]["values"]
    assert row[0] == per_manual["manual"][0]
    assert float(row[3]) == per_manual["noise_sigma"][0]  # the default: one sigma per manual
    assert float(row[4]) == per_manual["asm_component_acc"][0]
    conf = confusion(read_per_part(out / "per_part.csv")).to_numpy().ravel().tolist()
    found = [int(v) for v in re.findall(r'data-value="(\d+)">[\d,]+<br>', page)]
    assert found == conf


@pytest.mark.slow
def test_every_step_has_its_pictures(runs):
    out = runs / "random"
    df = read_per_part(out / "per_part.csv")
    index = json.loads((out / STEPS / INDEX).read_text())
    steps = df.groupby(["manual", "step"]).size()
    for (m, k), n in steps.items():
        for kind in ("manual", "noisy", "asm", "cor"):
            assert (out / STEPS / step_file(m, k, kind)).is_file()
        for kind in ("manual", "asm", "cor"):
            assert len(index["boxes"][m][k][kind]) == n
    data = json.loads(re.search(r'id="report-data">(.*?)</script>', (out / REPORT).read_text())[1])
    assert len(data["steps"]) == len(steps)
    assert data["runs"][0]["dir"] == STEPS


class Recorder:
    """Keeps every pose and records what it was shown: the noisy image (corrector view
    noisy) and the render of the assembler's result."""

    name = "recorder"
    needs = frozenset({"assembly_image"})
    seen: list = []

    def __init__(self, env) -> None:
        pass

    def correct(self, view):
        Recorder.seen.append((view.step, view.manual_image.copy(), view.assembly_image.copy()))
        return [("correct", p.pose) for p in view.parts]


@pytest.mark.parametrize(
    "track, noise", [("eca", None), ("style", None), ("eca", "gaussian:sigma=0-200,per=manual")]
)
def test_step_pictures_are_the_images_of_the_run(track, noise):
    """The noisy copy and the assembler's render the report draws are, pixel for pixel, what
    the run gave the assembler and the corrector (on the style track too: its manual image is
    drawn in the track's style; and with one sigma per manual, drawn over the run's manuals)."""
    Recorder.seen.clear()
    config = BenchConfig(
        corrector=f"{__name__}:Recorder",
        corrector_view="noisy",
        track=track,
        noise=noise,
        image_size=128,
        points_per_part=5,
        seed=3,
        isolation="in-process",
    )
    manuals = generated_manuals(2, 3, ManualConfig(min_steps=3, max_steps=3))
    df, _ = run_metrics(run_benchmark(manuals, config, progress=False))
    cfg = config.to_dict()
    noises = manual_noises(cfg["noise"], 3, [m.seed for m in manuals])
    with Renderer(128, 128) as renderer:
        frames = [
            f
            for m, n in zip(manuals, noises, strict=True)
            for f in step_frames(m, df[df["manual"] == manual_id(m)], cfg, renderer, n)
        ]
    assert len(frames) == len(Recorder.seen) == 6
    for (images, _), (k, noisy, shown) in zip(frames, Recorder.seen, strict=True):
        assert np.array_equal(images["noisy"], noisy), k
        assert np.array_equal(images["asm"], shown), k
        assert np.array_equal(images["cor"], shown), k  # it kept every pose


@pytest.mark.slow
def test_two_runs_side_by_side(runs, tmp_path):
    page = tmp_path / "cmp.html"
    r = CliRunner().invoke(
        main, ["report", str(runs / "identity"), str(runs / "random"), "--out", str(page)]
    )
    assert r.exit_code == 0, r.output
    text = page.read_text()
    rows = cells(text, "table1")
    assert [x["attrs"]["data-row"] for x in rows] == ["assembler", "corrected", "corrected"]
    data = json.loads(re.search(r'id="report-data">(.*?)</script>', text)[1])
    names = ("identity", "random")
    assert all(d["dir"].endswith(f"{n}/{STEPS}") for d, n in zip(data["runs"], names, strict=True))
    assert all(len(s["runs"]) == 2 for s in data["steps"])
    assert 'data-filter="differ"' in text


@pytest.mark.slow
def test_runs_on_other_manuals_seeds_or_tracks_are_refused(runs, tmp_path):
    other = tmp_path / "seed2"
    bench(other, "identity", seed=2)
    runner = CliRunner()
    page = str(tmp_path / "x.html")
    r = runner.invoke(main, ["report", str(runs / "identity"), str(other), "--out", page])
    assert r.exit_code == 2
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: runs differ in manuals")
    changes = (("seed", 7), ("noise", "gaussian:sigma=25"), ("corrector_view", "noisy"))
    for key, value in (*changes, ("track", "style")):
        copy = tmp_path / f"copy-{key}"
        shutil.copytree(runs / "random", copy)
        results = json.loads((copy / "results.json").read_text())
        results["config"][key] = value
        (copy / "results.json").write_text(json.dumps(results))
        r = runner.invoke(main, ["report", str(runs / "identity"), str(copy), "--out", page])
        assert r.exit_code == 2 and f"runs differ in {key}:" in r.output, r.output
    results["config"] = json.loads((runs / "random" / "results.json").read_text())["config"]
    results["metrics_version"] += "-old"  # scored by other definitions: no comparison
    (copy / "results.json").write_text(json.dumps(results))
    r = runner.invoke(main, ["report", str(runs / "identity"), str(copy), "--out", page])
    assert r.exit_code == 2 and "runs differ in metrics_version:" in r.output, r.output
    r = runner.invoke(main, ["report", str(runs / "identity"), str(runs / "random")])
    assert r.exit_code == 2 and "--out" in r.output
    r = runner.invoke(main, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "results.json: file not found" in r.output


@pytest.mark.slow
def test_missing_pictures_are_drawn_again(runs, tmp_path):
    copy = tmp_path / "run"
    shutil.copytree(runs / "identity", copy)
    shutil.rmtree(copy / STEPS)
    r = CliRunner().invoke(main, ["report", str(copy), "--no-progress"])
    assert r.exit_code == 0, r.output
    for f in (runs / "identity" / STEPS).rglob("*"):
        if f.is_file():
            assert (copy / STEPS / f.relative_to(runs / "identity" / STEPS)).read_bytes() == (
                f.read_bytes()
            ), f.name


@pytest.mark.slow
@pytest.mark.skipif(
    find_chromium() is None, reason="chromium is not installed: make system-deps (apt chromium)"
)
def test_report_in_headless_chromium(runs, tmp_path):
    shot = tmp_path / "report.png"
    load = load_page(runs / "random" / REPORT, screenshot=shot)
    assert load.errors == []
    facts = load.facts
    assert facts["tables"] >= 4 and facts["steps"] == 3  # Table 1, confusion, manuals, parts
    assert facts["images"] == 4 * 3 and facts["imagesLoaded"] > 0
    assert 'id="table1"' in load.dom and 'class="step"' in load.dom
    assert load.dom.count('loading="lazy"') == 4 * 3
    assert "http:" not in load.dom and "https:" not in load.dom  # nothing from a network
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
