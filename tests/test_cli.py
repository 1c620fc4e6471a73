"""`legoeca` commands of the foundation: render-manual, doctor, and clean user errors."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from PIL import Image

from legoeca.cli import main


@pytest.mark.slow
def test_render_manual_writes_every_step(tmp_path):
    out = tmp_path / "m"
    result = CliRunner().invoke(
        main, ["render-manual", "--seed", "2", "--out", str(out), "--size", "128"]
    )
    assert result.exit_code == 0, result.output
    manual = json.loads((out / "manual.json").read_text())
    images = sorted(out.glob("step_*.png"))
    assert len(images) == len(manual["steps"])
    first, last = (np.asarray(Image.open(p)) for p in (images[0], images[-1]))
    assert first.shape == (128, 128, 3)
    # not blank, and the model grows
    assert (first < 250).any(axis=-1).sum() > 100
    assert (last < 250).any(axis=-1).sum() > (first < 250).any(axis=-1).sum()


def test_unwritable_output_is_one_line_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = CliRunner().invoke(
        main, ["render-manual", "--out", str(blocker / "sub"), "--size", "64"]
    )
    assert result.exit_code == 2
    assert result.output.startswith("Error: ") and result.output.count("\n") == 1
    assert "Traceback" not in result.output


def test_doctor_reports_backends():
    result = CliRunner().invoke(main, ["doctor"])
    assert result.exit_code == 0, result.output
    text = result.output.lower()
    assert "python" in text and "osmesa" in text and "egl" in text


def test_doctor_check_fails_without_a_working_backend(monkeypatch):
    from legoeca import doctor
    from legoeca.render.backend import Probe

    broken = {n: Probe(n, False, f"lib{n} not found") for n in ("egl", "osmesa")}
    monkeypatch.setattr(doctor, "probe_backends", lambda names: broken)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    result = CliRunner().invoke(main, ["doctor", "--check"])
    assert result.exit_code == 1 and "no offscreen GL backend" in result.output
    assert CliRunner().invoke(main, ["doctor"]).exit_code == 0  # the report alone never fails
    working = dict(broken, osmesa=Probe("osmesa", True, "llvmpipe | 4.5 Mesa"))
    monkeypatch.setattr(doctor, "probe_backends", lambda names: working)
    assert CliRunner().invoke(main, ["doctor", "--check"]).exit_code == 0
    monkeypatch.setenv("PYOPENGL_PLATFORM", "egl")  # a forced backend must itself work
    assert CliRunner().invoke(main, ["doctor", "--check"]).exit_code == 1
