"""The perf scripts run end to end at the smallest sizes, so they cannot rot: the prepared GPU
check (perf/gpu_check.py) on CPU, and perf/perf_generate.py, whose old part crops (cut from a
full frame, docs/reference/shards.md "Part crops") also pin how the new crops relate to them."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

PERF = Path(__file__).resolve().parent.parent / "perf"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, PERF / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_gpu_check_runs_on_cpu_and_reports_every_number(tmp_path):
    gpu_check = _load("gpu_check")
    args = ["--device", "cpu", "--config", "tiny", "--manuals", "1", "--steps", "3"]
    args += ["--image-size", "64", "--egl-frames", "2", "--workers", "1", "--loader-workers", "1"]
    report = gpu_check.main([*args, "--precision", "fp32", "--out", str(tmp_path)])
    assert json.loads((tmp_path / "gpu_check.json").read_text()) == report
    assert report["train_steps"] == 3 and report["steps_per_s"] > 0
    assert 0.0 <= report["data_wait_share"] <= 1.0
    assert report["prepare_examples_per_s_per_core"] > 0 and report["cache_bytes_per_example"] > 0
    assert report["peak_gpu_gib"] is None and report["device"] == "cpu"
    from legoeca.render.backend import probe_backend

    egl, probe = report["egl"], probe_backend("egl")
    if not probe.ok:  # the report says why, in one line; the frame time is untested here
        assert list(egl) == ["error"] and egl["error"].strip(), egl
        pytest.skip(f"EGL does not open a context here ({probe.hint}): no EGL frame time")
    assert "error" not in egl, egl["error"]
    assert egl["ms_per_frame"] > 0 and egl["size"] == 64 and egl["parts"] > 0


@pytest.fixture(scope="module")
def fixed_crops():
    """A fixed set: the parts of manual 3's first steps at their poses and one stud off, with
    the old square (from a full frame's mask), the new square, and both crops."""
    from legoeca.manual import generate_manual
    from legoeca.render import Renderer
    from legoeca.scene import scene_items

    pg = _load("perf_generate")
    manual = generate_manual(3)
    placed = [p for s in manual.steps[:6] for p in s.parts]
    moved = [
        p.__class__(
            p.part_id,
            p.pose.__class__(p.pose.x + 1, p.pose.y, p.pose.z, (p.pose.yaw + 1) % 4),
            p.color,
        )
        for p in placed
    ]
    rows = []
    with Renderer(512, 512) as r:
        for item in scene_items(placed + moved):
            full = r.render([item], manual.camera, color=False, masks=True, depth=False)
            old = pg.full_frame_crop(r, item, manual.camera, 128, masks=True)
            new = r.render_part(item, manual.camera, crop=128, masks=True)
            rows.append(
                (pg.mask_square(full.masks >= 0), r.crop_square(item, manual.camera), old, new)
            )
    return pg, rows


def test_new_crop_covers_the_old_square_within_a_pixel(fixed_crops):
    pg, rows = fixed_crops
    assert len(rows) >= 20
    assert any(new_sq[2] > 128 for _, new_sq, _, _ in rows)  # both the 1x and the 2x path
    assert any(new_sq[2] <= 128 for _, new_sq, _, _ in rows)
    for old_sq, new_sq, _, _ in rows:
        assert pg.square_offset(old_sq, new_sq) <= 1, (old_sq, new_sq)


def test_new_crops_differ_from_old_within_the_measured_bounds(fixed_crops):
    _, rows = fixed_crops
    diff = np.concatenate(
        [np.abs(new.color.astype(np.int16) - old.color).ravel() for _, _, old, new in rows]
    )
    ious = [
        ((o.masks >= 0) & (n.masks >= 0)).sum() / ((o.masks >= 0) | (n.masks >= 0)).sum()
        for _, _, o, n in rows
    ]
    # measured on this set (docs/notes/2026-12-render-floor.md, "Part crops"): mean |diff| 10.0,
    # 10.0 % of values off by more than 32, mask IoU mean 0.94 (min 0.88); small parts differ most
    # (their old crops were magnified from a few dozen pixels)
    assert diff.mean() < 12 and (diff > 32).mean() < 0.12
    assert np.mean(ious) > 0.92 and min(ious) > 0.8


def test_perf_generate_reports_old_and_new_at_tiny_size(tmp_path):
    pg = _load("perf_generate")
    args = ["--manuals", "1", "--workers", "1", "--image-size", "64", "--steps", "2"]
    report = pg.main([*args, "--compare", "4", "--out", str(tmp_path)])
    assert json.loads((tmp_path / "perf_generate.json").read_text()) == report
    assert report["same_labels"] is True  # the crops change, nothing else
    for code in ("old", "new"):
        r = report[code]
        assert r["examples"] > 0 and r["images"] > r["examples"]
        assert r["whole_cpu_s"] > 0 and r["floor_cpu_s"] > 0 and r["whole_hours"] > 0
        assert abs(sum(r["mix"].values()) - 100.0) < 1e-6
    assert report["old"]["mix"] == report["new"]["mix"]
    assert report["crops"]["crops"] == 4 and report["crops"]["square_offset_max"] <= 1
    assert "render floor" in pg.format_report(report)
