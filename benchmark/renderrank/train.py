"""Training render-rank (``legoeca-bench train render-rank``; docs/models/render-rank.md).

The ``train`` step collects the train and val tables of a dataset (:mod:`.collect`: true and
wrong histories), fits a LightGBM lambdarank model on train, picks the decision margin that
maximises fixes minus breaks on val (one step at a time), and writes ``render-rank.txt``,
its card and the tables into ``--out``. The margin is then checked with the setwise chain on
development seeds (``legoeca-bench run render-rank -o model=... -o margin=M``) and set on the
card by the ``margin`` step.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from benchmark.errors import BenchError
from benchmark.trainers import Trainer, TrainJob, TrainStep
from legoeca.plugins import Option
from legoeca.shards import read_manifest

from .collect import HISTORIES, Table, collect_split
from .features import FEATURES
from .model import card_path, save_model, write_card

MARGINS = tuple(np.round(np.arange(-1.0, 4.01, 0.25), 2))
PARAMS = {
    "objective": "lambdarank",
    "metric": "ndcg",
    "eval_at": [1],
    "learning_rate": 0.05,
    "num_leaves": 31,
    "min_data_in_leaf": 20,
    "feature_fraction": 0.9,
    "deterministic": True,
    "force_row_wise": True,
    "verbosity": -1,
}


def fit(table: Table, rounds: int, seed: int = 0, threads: int = 1, **params):
    """A LightGBM lambdarank booster on a table (groups in order); ``params`` override."""
    import lightgbm

    data = lightgbm.Dataset(
        table.x, table.y, group=table.sizes, feature_name=list(FEATURES), free_raw_data=False
    )
    params = {**PARAMS, "seed": seed, "num_threads": threads, **params}
    return lightgbm.train(params, data, num_boost_round=rounds)


def outcomes(table: Table, score: np.ndarray, margin: float) -> dict[str, np.ndarray]:
    """Per group: whether the current pose is right, whether the decision moves, and whether
    it lands on a right pose (the same rule as the corrector's)."""
    starts = table.starts()
    right = table.y[starts].astype(bool)
    moves = np.zeros(len(starts), bool)
    lands = np.zeros(len(starts), bool)
    for g, (a, n) in enumerate(zip(starts, table.sizes, strict=True)):
        if n < 2:
            continue
        top = a + 1 + int(np.argmax(score[a + 1 : a + n]))
        if score[top] - score[a] > margin:
            moves[g], lands[g] = True, bool(table.y[top])
    return {"right": right, "moves": moves, "lands": lands}


def tally(table: Table, out: dict[str, np.ndarray]) -> dict:
    """Fixes and breaks per history: fixed = wrong part moved onto a right pose; broken =
    right part moved (merged candidates never repeat the current pose)."""
    res = {}
    for h, name in enumerate(HISTORIES):
        g = table.groups[:, 3] == h
        wrong, right = g & ~out["right"], g & out["right"]
        res[name] = {
            "wrong": int(wrong.sum()),
            "fixed": int((wrong & out["moves"] & out["lands"]).sum()),
            "right": int(right.sum()),
            "broken": int((right & out["moves"]).sum()),
        }
    return res


def rc_outcomes(table: Table) -> dict[str, np.ndarray]:
    """render-compare's own decisions, read from its ``rc_pick`` feature."""
    pick = table.x[:, FEATURES.index("rc_pick")] > 0
    score = np.where(pick, 1.0, 0.0)
    return outcomes(table, score, 0.5)


def recall(table: Table) -> float:
    """Share of wrong parts whose candidates hold a right pose."""
    starts = table.starts()
    wrong = ~table.y[starts].astype(bool)
    has = np.array([table.y[a : a + n].max() for a, n in zip(starts, table.sizes, strict=True)])
    return float(has[wrong].mean()) if wrong.any() else 0.0


def _tables(job: TrainJob, out: Path, limit: int | None) -> tuple[Table, Table, float]:
    """The train and val tables; each manual's is kept in ``out/tables`` as it is done, and
    ``--resume`` reuses what is there."""
    workers = getattr(job.pool, "workers", 1) or 1
    t0 = time.perf_counter()
    cache = out / "tables"
    if not job.resume and cache.is_dir():
        for old in cache.glob("*.npz"):
            old.unlink()
    tables = {}
    for split in ("train", "val"):
        job.say(f"render-rank: collecting {split} (true and wrong histories, {workers} workers)")
        tables[split] = collect_split(job.data, split, job.seed, job.pool, limit=limit, cache=cache)
    return tables["train"], tables["val"], time.perf_counter() - t0


def _train(job: TrainJob) -> str:
    if job.out is None:
        raise BenchError("trainer 'render-rank' step 'train' needs --out RUN (the run folder)")
    out = Path(job.out)
    out.mkdir(parents=True, exist_ok=True)
    train, val, t_data = _tables(job, out, job.options.get("limit"))
    if not len(train.sizes) or not train.y.any():
        raise BenchError(f"render-rank: no labelled candidates in {job.data}'s train split")
    t0 = time.perf_counter()
    booster = fit(train, job.options.get("rounds", 300), job.seed, getattr(job.pool, "workers", 1))
    t_fit = time.perf_counter() - t0
    score = booster.predict(val.x)
    nets = {}
    for m in MARGINS:
        t = tally(val, outcomes(val, score, float(m)))
        nets[float(m)] = sum(v["fixed"] - v["broken"] for v in t.values())
    margin = max(nets, key=lambda m: (nets[m], m))
    gain = booster.feature_importance("gain")
    made = read_manifest(Path(job.data)).config
    card = {
        "data": str(job.data),
        "data_config": {k: made.get(k) for k in ("manuals", "seed", "noise", "manual", "splits")},
        "seed": job.seed,
        "margin": margin,
        "margin_from": "val split, fixes - breaks per step",
        "rounds": booster.num_trees(),
        "params": PARAMS,
        "features": list(FEATURES),
        "importance_gain": {f: round(float(g), 1) for f, g in zip(FEATURES, gain, strict=True)},
        "train": {"groups": len(train.sizes), "rows": len(train.y), "recall": recall(train)},
        "val": {
            "groups": len(val.sizes),
            "rows": len(val.y),
            "recall": recall(val),
            "render_rank": tally(val, outcomes(val, score, margin)),
            "render_compare": tally(val, rc_outcomes(val)),
            "net_by_margin": nets,
        },
        "seconds": {"tables": round(t_data, 1), "fit": round(t_fit, 1)},
    }
    model = out / "render-rank.txt"
    save_model(booster, model, card)
    return json.dumps(card["val"], indent=1) + f"\nwrote {model} and {card_path(model).name}"


def _margin(job: TrainJob) -> str:
    """Set the decision margin on a model's card (chosen with the setwise chain)."""
    model = Path(job.options["model"])
    path = card_path(model)
    if not path.is_file():
        raise BenchError(f"render-rank: {path} does not exist")
    card = json.loads(path.read_text())
    card["margin"] = float(job.options["margin"])
    card["margin_from"] = job.options.get("note") or "setwise chain on development seeds"
    write_card(model, card)
    return f"{path}: margin {card['margin']}"


TRAINER = Trainer(
    "render-rank",
    {
        "train": TrainStep(
            _train,
            "collect train/val tables (true and wrong histories), fit the ranker, write --out",
            (
                Option("rounds", int, default=300, bounds=(1, 10_000), help="boosting rounds"),
                Option("limit", int, bounds=(1, 10**6), help="at most this many manuals a split"),
            ),
        ),
        "margin": TrainStep(
            _margin,
            "set the decision margin on a model's card (after the setwise check)",
            (
                Option("model", Path, required=True, help="the model file RUN/render-rank.txt"),
                Option("margin", float, required=True, bounds=(-100.0, 100.0), help="the margin"),
                Option("note", str, help="how the margin was chosen (recorded on the card)"),
            ),
        ),
    },
)
