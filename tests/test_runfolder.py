"""The run folder (benchmark/runfolder.py): the manual source is chosen, recorded and read back
one way, a written run reads back as it was written, and runs that differ are refused."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from benchmark.config import BenchConfig
from benchmark.errors import BenchError
from benchmark.report import write_run
from benchmark.runfolder import (
    CONFUSION,
    DEFAULT_GENERATED,
    PER_MANUAL,
    PER_PART,
    RESULTS,
    ManualSource,
    load_run,
    load_runs,
    run_manuals,
    run_names,
)
from benchmark.runner import results_table, run_benchmark
from benchmark.tracks import get_track


def test_choose_resolves_the_step_range_and_refuses_what_does_not_apply(tmp_path):
    eca, unseen = get_track("eca"), get_track("unseen")
    generated = ManualSource.choose(eca, min_steps=4)
    default = eca.generator_config(None, None)
    assert generated == ManualSource(
        generated=DEFAULT_GENERATED, min_steps=4, max_steps=max(default.max_steps, 4)
    )
    assert ManualSource.choose(eca, tmp_path, "val", 3) == ManualSource(
        data=str(tmp_path), split="val", limit=3
    )
    mistakes = [
        ((eca, tmp_path, "test", None, 2), "give either --data DIR or --manuals N, not both"),
        ((unseen, tmp_path), "--track unseen generates its own manuals; --data does not apply"),
        ((eca, tmp_path, "test", None, None, 3), "--min-steps/--max-steps apply to generated"),
        ((eca, None, "test", 5), "--limit applies to --data only"),
    ]
    for args, message in mistakes:
        with pytest.raises(BenchError, match=message.replace("(", r"\(")):
            ManualSource.choose(*args)


def test_the_record_reads_back_as_the_source_it_was():
    unseen = get_track("unseen")
    source = ManualSource.choose(unseen, n_manuals=2, min_steps=3, max_steps=3)
    manuals = source.manuals(unseen, 5)
    record = source.to_record(manuals)
    assert record == {
        "generated": 2,
        "manual_seed_from": manuals[0].seed,
        "manual_config": {"min_steps": 3, "max_steps": 3},
    }
    assert list(record) == ["generated", "manual_seed_from", "manual_config"]  # results.json
    assert ManualSource.from_record(json.loads(json.dumps(record))) == source
    data = ManualSource(data="/some/where", split="train", limit=None)
    assert data.to_record([]) == {"data": "/some/where", "split": "train", "limit": None}
    assert ManualSource.from_record(data.to_record([])) == data
    # a record from before step ranges were recorded: the generator's default
    assert ManualSource.from_record({"generated": 4}) == ManualSource(generated=4)
    for junk in ({}, {"data": "x"}, {"generated": "many"}, None):
        with pytest.raises(BenchError, match="config.source"):
            ManualSource.from_record(junk)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A one-manual identity run written by report.write_run."""
    eca = get_track("eca")
    source = ManualSource.choose(eca, n_manuals=1, min_steps=1, max_steps=2)
    config = BenchConfig(
        "identity", image_size=64, points_per_part=5, seed=3, isolation="in-process"
    )
    manuals = source.manuals(eca, config.seed)
    results = run_benchmark(manuals, config, progress=False)
    out = tmp_path_factory.mktemp("runs") / "identity"
    text = write_run(out, results, manuals, config, source, pictures=0)
    return out, results, manuals, source, text


def test_a_written_run_reads_back(written):
    out, results, manuals, source, text = written
    assert {p.name for p in out.iterdir()} == {RESULTS, PER_PART, PER_MANUAL, CONFUSION}
    assert f"wrote {out}/{RESULTS}, {PER_PART}, {PER_MANUAL}, {CONFUSION}" in text
    run = load_run(out)
    assert run.config["source"] == source.to_record(manuals)
    assert [m.to_json() for m in run_manuals(run.config)] == [m.to_json() for m in manuals]
    expected = results_table(results).astype({"manual": str})
    pd.testing.assert_frame_equal(
        run.per_part[expected.columns], expected, check_dtype=False, check_exact=False
    )
    assert list(run.per_manual["manual"]) == [str(m.seed) for m in manuals]
    assert run_names(out) == ("identity", "eca")
    assert run_names(out / "nowhere") == ("corrector", "eca")


def test_runs_shown_together_are_labelled_apart_and_must_agree(written, tmp_path):
    out = written[0]
    twin = tmp_path / "identity"
    shutil.copytree(out, twin)
    labels = [r.label for r in load_runs([out, twin])]
    assert labels == ["identity (identity) #1", "identity (identity) #2"]
    results = json.loads((twin / RESULTS).read_text())
    results["config"]["noise"] = "gaussian:sigma=1"
    (twin / RESULTS).write_text(json.dumps(results))
    with pytest.raises(BenchError, match="runs differ in noise"):
        load_runs([out, twin])
    with pytest.raises(BenchError, match="not a legoeca-bench run folder"):
        load_run(tmp_path / "nothing")
