"""Every step of a benchmark run as small pictures, for the HTML report (docs/guide/benchmark.md,
"Report").

Per drawn step four thumbnails go into ``RUN/steps/MANUAL/``: the manual image, the noisy copy the
assembler saw, the assembler's result (the corrected history plus its poses) and the corrected
result; ``RUN/steps/steps.json`` holds where each of the step's parts is on each picture, and
the rule (:mod:`benchmark.step_choice`) that chose the drawn steps.
Everything is rebuilt after the run, in the harness, from per_part.csv, the manuals and the
run's config: the manual image is drawn as the run drew it, and the noisy copy is drawn from the
same stream (:func:`legoeca.seeds.bench_noise_rng`), so it is the very image the assembler got.
Nothing here runs while the corrector does, so nothing it can reach changes.
"""

from __future__ import annotations

import bisect
import json
import shutil
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.runfolder import PER_PART, STEPS
from benchmark.setwise import manual_noises
from benchmark.step_choice import OLD_RULE, THUMBS, chosen_steps, encoding
from legoeca import atomic
from legoeca.assembly import Placement, Pose
from legoeca.manual import Manual
from legoeca.noise import NoiseConfig
from legoeca.shards.writer import sha256_file

INDEX = "steps.json"
#: 3: a step's pictures equal to another of its pictures are not written (``same``); 2: the
#: rule and ``None`` boxes for steps not drawn; 1 drew every step
INDEX_VERSION = 3
#: a picture that may stand for another of its step when their pixels are equal: a clean
#: manual's noisy copy is its manual image, and a step the corrector left as it was has its
#: corrected render equal to the assembler's
SHARED = {"noisy": "manual", "cor": "asm"}
#: each picture of a step: its file suffix (renders are flat colour: PNG; noise: JPEG)
KINDS: dict[str, str] = {"manual": "png", "noisy": "jpg", "asm": "png", "cor": "png"}
JPEG_QUALITY = 60  # noise does not compress: 60 keeps it visible at about 15 kB
BOX_SCALE = 1000  # boxes are stored as (left, top, right, bottom) in 1/1000 of the image


@dataclass(frozen=True)
class StepScene:
    """What one step's pictures show, rebuilt from per_part.csv rows and the manual."""

    truth: list[Placement]  # the ground-truth model after the step (the manual image)
    history: list[Placement]  # the corrected history before the step
    before: list[Placement]  # the step's parts at the assembler's poses
    after: list[Placement]  # the step's parts at the corrector's poses


def step_scene(manual: Manual, rows: pd.DataFrame, step: int) -> StepScene:
    """The scenes of step ``step`` of ``manual`` (``rows``: that manual's per_part.csv rows)."""
    return manual_scenes(manual, rows)[step]


def manual_scenes(manual: Manual, rows: pd.DataFrame) -> list[StepScene]:
    """:func:`step_scene` of every step of ``manual``, reading the rows once."""
    rows = rows.sort_values(["step", "part"], kind="stable")
    color_of = {
        (int(k), int(i)): p.color for k, s in enumerate(manual.steps) for i, p in enumerate(s.parts)
    }
    steps = rows["step"].astype(int).tolist()
    keys = zip(steps, rows["part"].astype(int).tolist(), strict=True)
    colors = [color_of[key] for key in keys]
    ids = rows["part_id"].astype(str).tolist()

    def placed(who: str) -> list[Placement]:
        cols = [rows[f"{who}_{c}"].tolist() for c in ("x", "y", "z", "yaw")]
        return [
            Placement(i, Pose(float(x), int(y), float(z), int(yaw)), c)
            for i, x, y, z, yaw, c in zip(ids, *cols, colors, strict=True)
        ]

    asm, cor = placed("asm"), placed("cor")
    out, truth = [], []
    for k, s in enumerate(manual.steps):
        truth = truth + list(s.parts)
        a, b = bisect.bisect_left(steps, k), bisect.bisect_right(steps, k)
        out.append(StepScene(truth=truth, history=cor[:a], before=asm[a:b], after=cor[a:b]))
    return out


def boxes(masks: np.ndarray, indices: Iterable[int]) -> dict[int, tuple[int, int, int, int]]:
    """Pixel boxes (left, top, right, bottom) of the visible pixels of some render items (the
    extremes of each item's pixels grown by 2), all found in one pass over the masks."""
    from scipy import ndimage

    wanted = sorted({int(i) for i in indices})
    if not wanted:
        return {}
    lo, hi = wanted[0], wanted[-1]
    labels = masks.astype(np.int32) - (lo - 1)  # items lo..hi -> labels 1..hi - lo + 1
    labels[(masks < lo) | (masks > hi)] = 0
    found = ndimage.find_objects(labels, max_label=hi - lo + 1)
    out = {}
    for i in wanted:
        box = found[i - lo]
        if box is not None:
            rows, cols = box
            out[i] = (cols.start - 2, rows.start - 2, cols.stop - 1 + 2, rows.stop - 1 + 2)
    return out


def _scaled_boxes(masks: np.ndarray, first: int, n: int) -> list[list[int] | None]:
    """Boxes of items first..first+n-1 in 1/1000 of the image (None: not visible)."""
    h, w = masks.shape
    found = boxes(masks, range(first, first + n))
    out: list[list[int] | None] = []
    for i in range(first, first + n):
        if i not in found:
            out.append(None)
            continue
        left, top, right, bottom = found[i]
        out.append(
            [
                max(0, left * BOX_SCALE // w),
                max(0, top * BOX_SCALE // h),
                min(BOX_SCALE, (right + 1) * BOX_SCALE // w),
                min(BOX_SCALE, (bottom + 1) * BOX_SCALE // h),
            ]
        )
    return out


def thumb_size(image_size: int, rule: str = OLD_RULE) -> int:
    """The side of a run's thumbnails under ``rule``."""
    return min(THUMBS[rule], int(image_size))


def _thumbnail(image: np.ndarray, side: int):
    """A nearest-pixel thumbnail: every kept pixel is a pixel of the image, so the noisy
    copy keeps its full noise (an averaging filter would smooth it away)."""
    from PIL import Image

    pil = Image.fromarray(np.asarray(image, np.uint8)).convert("RGB")
    return pil if pil.width == side else pil.resize((side, side), Image.Resampling.NEAREST)


def _palette(image):
    """The same pixels as a palette image when they have at most 256 colours (lossless: flat
    renders have about 100; 40 % fewer PNG bytes), else the image itself."""
    from PIL import Image

    rgb = np.asarray(image, np.uint32).reshape(-1, 3)
    keys, index = np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2], return_inverse=True)
    if len(keys) > 256:
        return image
    out = Image.fromarray(index.reshape(image.height, image.width).astype(np.uint8), "P")
    colours = np.stack([keys >> 16, keys >> 8 & 255, keys & 255], axis=1).astype(np.uint8)
    out.putpalette(colours.ravel().tolist())
    return out


def _save(image, path: Path, plan: dict | None = None) -> None:
    """Write one thumbnail (PNG or JPEG by suffix) through a temporary name, encoded as
    ``plan`` says (:func:`benchmark.step_choice.encoding`; default: rule ``all``'s)."""
    quality = JPEG_QUALITY if plan is None else int(plan["quality"])
    with atomic.writing(path) as tmp:
        if path.suffix == ".jpg":
            image.save(tmp, "JPEG", quality=quality)
        else:
            if plan is not None and plan["palette"]:
                image = _palette(image)
            image.save(tmp, "PNG")  # zlib level 6: optimize=True saves 10 % for 4x the time


def step_file(manual: str, step: int, kind: str) -> str:
    """A thumbnail's path inside ``RUN/steps``."""
    return f"{manual}/{step:03d}-{kind}.{KINDS[kind]}"


def step_frames(
    manual: Manual,
    rows: pd.DataFrame,
    config: dict,
    renderer,
    noise: NoiseConfig,
    only: Iterable[int] | None = None,
) -> Iterator[tuple[dict[str, np.ndarray], dict[str, list]]]:
    """Per step of one manual (of the steps ``only``, default all, in order): the full-size
    manual image, noisy copy, assembler's and corrected renders, and the boxes of the step's
    parts on the manual, assembler and corrected pictures (``rows``: the manual's per_part.csv
    rows; ``config``: results.json's; ``noise``: the manual's,
    ``benchmark.setwise.manual_noises`` over the run's manuals).

    The renderer is sized like the run's images. Renders use ``reuse=True``, as the run does:
    a scene drawn twice (the assembler's shape equal to the truth, identity's corrected shape
    equal to the shown one) is drawn once.
    """
    from benchmark.sources import with_image_size
    from benchmark.tracks import track_of
    from legoeca.noise import apply_noise
    from legoeca.scene import scene_items
    from legoeca.seeds import bench_noise_rng

    manual = with_image_size(manual, int(config["image_size"]))
    style = track_of(config).drawing()  # the manual image as the run drew it
    cam = manual.camera
    keep = None if only is None else set(only)
    scenes = manual_scenes(manual, rows)
    for k, step in enumerate(manual.steps):
        if keep is not None and k not in keep:
            continue
        scene = scenes[k]
        truth = renderer.render(scene_items(scene.truth), cam, depth=False, reuse=True, style=style)
        rng = bench_noise_rng(int(config["seed"]), manual.seed, k)
        noisy, _ = apply_noise(truth.color, rng, noise)
        shown = scene_items(scene.history + scene.before)
        before = renderer.render(shown, cam, depth=False, reuse=True)
        after = renderer.render(
            scene_items(scene.history + scene.after), cam, depth=False, reuse=True
        )
        images = {"manual": truth.color, "noisy": noisy, "asm": before.color, "cor": after.color}
        n_prev, n_hist, n = len(scene.truth) - len(step.parts), len(scene.history), len(step.parts)
        yield (
            images,
            {
                "manual": _scaled_boxes(truth.masks, n_prev, n),
                "asm": _scaled_boxes(before.masks, n_hist, n),
                "cor": _scaled_boxes(after.masks, n_hist, n),
            },
        )


def manual_step_pictures(
    manual: Manual,
    rows: pd.DataFrame,
    config: dict,
    renderer,
    folder: Path,
    noise: NoiseConfig,
    plan: dict | None = None,
) -> list[dict[str, list] | None]:
    """Write the thumbnails of the chosen steps of one manual into ``folder`` (``RUN/steps``)
    and return, per step, the boxes of its parts (:func:`step_frames`; ``None``: not drawn).
    ``plan``: ``{"side": thumbnail side, "steps": {manual: steps}}``, default every step."""
    from benchmark.sources import manual_id

    mid = manual_id(manual)
    side = thumb_size(config["image_size"]) if plan is None else int(plan["side"])
    ks = list(range(len(manual.steps))) if plan is None else list(plan["steps"].get(mid, []))
    out: list[dict[str, list] | None] = [None] * len(manual.steps)
    if ks:
        (folder / mid).mkdir(parents=True, exist_ok=True)
    frames = step_frames(manual, rows, config, renderer, noise, ks)
    for k, (images, found) in zip(ks, frames, strict=True):
        thumbs = {kind: _thumbnail(image, side) for kind, image in images.items()}
        same = _same(thumbs) if plan is not None and plan.get("share") else {}
        for kind, thumb in thumbs.items():
            if kind not in same:
                _save(thumb, folder / step_file(mid, k, kind), plan)
        out[k] = {**found, "same": same} if same else found
    return out


def _same(thumbs: dict) -> dict[str, str]:
    """The kinds of :data:`SHARED` whose thumbnail has the very pixels of the one it may
    stand for: those are not written, and the report shows the other file in their place."""
    return {
        kind: other
        for kind, other in SHARED.items()
        if np.array_equal(np.asarray(thumbs[kind]), np.asarray(thumbs[other]))
    }


def _chunk_task(
    manuals: list[tuple[Manual, NoiseConfig]],
    df: pd.DataFrame,
    config: dict,
    folder: Path,
    plan: dict,
) -> dict[str, list]:
    """Draw the step pictures of some (manual, noise) pairs in one process (one renderer)."""
    from benchmark.sources import manual_id
    from legoeca.render import Renderer

    size = int(config["image_size"])
    with Renderer(size, size) as renderer:
        return {
            manual_id(m): manual_step_pictures(
                m, df[df["manual"] == manual_id(m)], config, renderer, folder, noise, plan
            )
            for m, noise in manuals
        }


def read_index(run: Path) -> dict | None:
    """``RUN/steps/steps.json`` if it was drawn from the run's current per_part.csv."""
    path = Path(run) / STEPS / INDEX
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if index.get("version") not in (1, 2, INDEX_VERSION):
        return None
    if index.get("per_part_sha256") != sha256_file(Path(run) / PER_PART):
        return None
    index.setdefault("rule", OLD_RULE)  # version 1 drew every step
    return index


def none_index(run: Path) -> dict:
    """The index of a run drawn with rule ``none``: no pictures, no ``RUN/steps`` (a folder
    left by an earlier drawing is removed, as it would be stale)."""
    shutil.rmtree(Path(run) / STEPS, ignore_errors=True)
    return {"version": INDEX_VERSION, "rule": "none", "thumb": 0, "files": KINDS, "boxes": {}}


def write_step_pictures(
    run: Path,
    df: pd.DataFrame,
    manuals: list[Manual],
    config: dict,
    workers: int = 1,
    progress: bool = True,
    rule: str = OLD_RULE,
) -> dict:
    """Draw the thumbnails of the steps ``rule`` chooses (:mod:`benchmark.step_choice`) into
    ``RUN/steps`` (replacing what was there) and write ``steps.json`` last; return the index.
    ``workers`` local processes share the manuals; rule ``none`` draws no folder at all.

    The folder is built as ``steps.tmp`` and renamed, so an interrupted drawing leaves the
    previous pictures or none, never a mix.
    """
    from tqdm import tqdm

    from benchmark.sources import manual_id

    run = Path(run)
    if rule == "none":
        return none_index(run)
    final = run / STEPS
    tmp = atomic.temp_path(final)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    wanted = set(df["manual"].astype(str))
    # each manual's noise as the run drew it: over all of the run's manuals (``manuals``)
    noises = manual_noises(str(config["noise"]), int(config["seed"]), [m.seed for m in manuals])
    todo = [(m, n) for m, n in zip(manuals, noises, strict=True) if manual_id(m) in wanted]
    side = thumb_size(config["image_size"], rule)
    plan = {**encoding(rule), "side": side, "steps": chosen_steps(df, rule, int(config["seed"]))}
    found: dict[str, list] = {}
    bar = tqdm(total=len(todo), unit="manual", desc="step pictures", disable=not progress)
    try:
        for part in _run_chunks(todo, df, config, tmp, workers, plan):
            found.update(part)
            bar.update(len(part))
    finally:
        bar.close()
    index = {
        "version": INDEX_VERSION,
        "per_part_sha256": sha256_file(run / PER_PART),
        "image_size": int(config["image_size"]),
        "rule": rule,
        "encoding": encoding(rule),
        "thumb": side,
        "files": KINDS,
        "boxes": {m: found[m] for m in sorted(found)},
    }
    (tmp / INDEX).write_text(json.dumps(index, separators=(",", ":"), sort_keys=True) + "\n")
    shutil.rmtree(final, ignore_errors=True)
    atomic.commit(tmp, final)
    return index


def _run_chunks(
    manuals: list[tuple[Manual, NoiseConfig]],
    df: pd.DataFrame,
    config: dict,
    folder: Path,
    workers: int,
    plan: dict,
) -> Iterator[dict[str, list]]:
    """The boxes of each manual, a chunk at a time, drawn here or on ``workers`` processes."""
    if workers <= 1 or len(manuals) <= 1:
        for m in manuals:
            yield _chunk_task([m], df, config, folder, plan)
        return
    from legoeca.executors import ExecutorConfig, open_executor

    size = max(1, -(-len(manuals) // (4 * workers)))
    chunks = [manuals[i : i + size] for i in range(0, len(manuals), size)]
    with open_executor(ExecutorConfig(workers=workers)) as pool:
        tasks = []
        for c in chunks:
            ids = [str(m.seed) for m, _ in c]
            part = {**plan, "steps": {i: plan["steps"].get(i, []) for i in ids}}
            tasks.append((c, df[df["manual"].isin(ids)], config, folder, part))
        names = [f"step pictures of manuals {c[0][0].seed}..{c[-1][0].seed}" for c in chunks]
        for _, part in pool.map_unordered(_chunk_task, tasks, names):
            yield part


def ensure_step_pictures(
    run: Path,
    df: pd.DataFrame,
    manuals_of: Callable[[], list[Manual]],
    config: dict,
    workers: int = 1,
    progress: bool = True,
    rule: str | None = None,
) -> dict:
    """The run's step index, drawing the pictures first when they are missing, were drawn
    from another per_part.csv or by another rule than ``rule`` (``manuals_of`` is called only
    then). ``rule`` None: keep what is drawn, else draw by the run's recorded rule
    (results.json ``config.step_pictures``), else by the default."""
    from benchmark.step_choice import DEFAULT_RULE

    index = read_index(run)
    if index is not None and rule in (None, index["rule"]):
        return index
    rule = rule or str(config.get("step_pictures") or DEFAULT_RULE)
    if rule == "none":
        return none_index(run)
    return write_step_pictures(run, df, manuals_of(), config, workers, progress, rule)
