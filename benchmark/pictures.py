"""Pictures of corrected steps in the manner of the paper's figure 9.

Each picture shows one step in three panels: the manual image; the predicted shape with the
assembler's poses, red boxes around the step's parts that were wrong before correction; the
predicted shape after correction, green boxes around the parts the corrector fixed, blue boxes
around every part still wrong (this step's and the accumulated errors of the history) and
magenta boxes around parts the corrector broke. Everything is rebuilt from the per-part table
and the manual, so pictures can be drawn after the run, in the main process.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from PIL import Image, ImageDraw

from benchmark.steps import boxes, step_scene
from legoeca.manual import Manual
from legoeca.scene import scene_items

RED, GREEN, BLUE, MAGENTA = (220, 20, 20), (20, 170, 40), (30, 70, 230), (200, 0, 200)
CAPTION_H = 34


def pick_steps(df: pd.DataFrame, n: int) -> list[tuple[str, int]]:
    """Up to n (manual, step) pairs worth showing: most fixes first, one per manual first."""
    if n <= 0 or df.empty:
        return []
    g = df.assign(fixed=(df.asm_correct == 0) & (df.cor_correct == 1), wrong=df.asm_correct == 0)
    per = g.groupby(["manual", "step"], sort=True)[["fixed", "wrong"]].sum().reset_index()
    per = per[per.wrong > 0].sort_values(
        ["fixed", "wrong", "manual", "step"], ascending=[False, False, True, True], kind="stable"
    )
    chosen: list[tuple[str, int]] = []
    seen: set[str] = set()
    for only_new in (True, False):
        for m, k in zip(per.manual, per.step, strict=True):
            if len(chosen) >= n:
                return chosen
            if (only_new and m in seen) or (str(m), int(k)) in chosen:
                continue
            chosen.append((str(m), int(k)))
            seen.add(m)
    return chosen


def draw_step(manual: Manual, rows: pd.DataFrame, step: int, renderer, path: str | Path) -> None:
    """Write the three-panel picture of one step of one manual (rows: that manual's rows)."""
    scene = step_scene(manual, rows, step)
    rows = rows.sort_values(["step", "part"], kind="stable")
    hist = rows[rows.step < step]
    cur = rows[rows.step == step]
    history, before, after = scene.history, scene.before, scene.after
    cam = manual.camera
    manual_img = renderer.render(
        scene_items(scene.truth), cam, color=True, masks=False, depth=False
    ).color
    res_b = renderer.render(scene_items(history + before), cam, color=True, masks=True, depth=False)
    res_a = renderer.render(scene_items(history + after), cam, color=True, masks=True, depth=False)
    n_hist = len(history)
    asm_ok = cur["asm_correct"].to_numpy() == 1
    cor_ok = cur["cor_correct"].to_numpy() == 1
    hist_ok = hist["cor_correct"].to_numpy() == 1
    red = [n_hist + i for i in np.flatnonzero(~asm_ok)]
    green = [n_hist + i for i in np.flatnonzero(~asm_ok & cor_ok)]
    magenta = [n_hist + i for i in np.flatnonzero(asm_ok & ~cor_ok)]
    blue = list(np.flatnonzero(~hist_ok)) + [n_hist + i for i in np.flatnonzero(~asm_ok & ~cor_ok)]
    panels = [
        (manual_img, {}, f"manual, step {step}"),
        (res_b.color, {RED: red}, f"assembler: {int((~asm_ok).sum())} of {len(cur)} wrong"),
        (
            res_a.color,
            {GREEN: green, BLUE: blue, MAGENTA: magenta},
            f"corrected: {len(green)} fixed, {len(blue)} wrong, {len(magenta)} broken",
        ),
    ]
    images = []
    for img, groups, caption in panels:
        pil = Image.fromarray(np.asarray(img, np.uint8)).convert("RGB")
        draw = ImageDraw.Draw(pil)
        masks = res_b.masks if RED in groups else res_a.masks
        for colour, idx in groups.items():
            for box in boxes(masks, [int(i) for i in idx]).values():
                draw.rectangle(box, outline=colour, width=2)
        framed = Image.new("RGB", (pil.width, pil.height + CAPTION_H), "white")
        framed.paste(pil, (0, CAPTION_H))
        ImageDraw.Draw(framed).text((6, 8), caption, fill=(0, 0, 0))
        images.append(framed)
    sheet = Image.new(
        "RGB", (sum(i.width for i in images) + 8 * (len(images) - 1), images[0].height), "white"
    )
    x = 0
    for im in images:
        sheet.paste(im, (x, 0))
        x += im.width + 8
    ImageDraw.Draw(sheet).text(
        (6, sheet.height - 16),
        f"manual {rows['manual'].iloc[0]}  red: wrong before correction  green: fixed  "
        "blue: still wrong (incl. history)  magenta: broken",
        fill=(60, 60, 60),
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(path)


def draw_pictures(
    df: pd.DataFrame, manuals: dict[str, Manual], renderer, out: str | Path, n: int = 4
) -> list[Path]:
    """Draw up to n step pictures into folder `out`; return their paths."""
    paths = []
    for manual_id, step in pick_steps(df, n):
        path = Path(out) / f"manual-{manual_id}-step-{step:02d}.png"
        draw_step(manuals[manual_id], df[df["manual"] == manual_id], step, renderer, path)
        paths.append(path)
    return paths
