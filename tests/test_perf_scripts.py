"""The prepared GPU check (perf/gpu_check.py) runs end to end on CPU at the smallest sizes, so
it cannot rot between the rare sessions that have a GPU to run it on."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

PERF = Path(__file__).resolve().parent.parent / "perf"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, PERF / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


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
    egl = report["egl"]
    assert "error" in egl or (egl["ms_per_frame"] > 0 and egl["size"] == 64)
