"""docs/reference/conventions.md says what the code does: its parts table is `legoeca parts --format
markdown`, and the numbers it states for the grid, the camera and the images are the code's."""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from legoeca.assembly import GRID_ORIGIN, GRID_SHAPE, GRID_SPAN_LDU, VOXEL_LDU, part_grid
from legoeca.camera import DEFAULT_AZIMUTH, DEFAULT_ELEVATION
from legoeca.cli import main
from legoeca.genconfig import GenerateConfig
from legoeca.manual import MAX_STEPS, ManualConfig
from legoeca.parts import default_catalog
from legoeca.parts.geometry import PLATE_HEIGHT, STUD_HEIGHT, STUD_PITCH, STUD_RADIUS

DOC = Path(__file__).resolve().parents[1] / "docs" / "reference" / "conventions.md"
TABLE = re.compile(
    r"<!-- parts table: `legoeca parts --format markdown` -->\n(.*?)\n<!-- end of parts table -->",
    re.S,
)


def _text() -> str:
    return DOC.read_text()


def _section(n: int) -> str:
    """The text of section `## n.` up to the next section, with line breaks as spaces."""
    m = re.search(rf"^## {n}\. .*?(?=^## |\Z)", _text(), re.S | re.M)
    assert m, f"docs/reference/conventions.md has no section {n}"
    return " ".join(m.group(0).split())


def _g(v: float) -> str:
    return f"{v:g}"


def test_sections_keep_the_numbering_the_code_cites():
    titles = re.findall(r"^## (\d+)\. (.+)$", _text(), re.M)
    assert [int(n) for n, _ in titles] == list(range(1, 9))
    words = ["units", "part", "rotation", "validity", "voxels", "made", "scanet", "metrics"]
    for (_, title), word in zip(titles, words, strict=True):
        assert word in title.lower(), title


def test_the_parts_table_is_the_command_output():
    m = TABLE.search(_text())
    assert m, "docs/reference/conventions.md lost its parts table markers"
    out = CliRunner().invoke(main, ["parts", "--format", "markdown"])
    assert out.exit_code == 0, out.output
    assert m.group(1).strip() == out.output.strip(), (
        "regenerate the table in docs/reference/conventions.md §2 with "
        "`legoeca parts --format markdown`"
    )
    assert len(m.group(1).strip().splitlines()) == 2 + len(default_catalog())


def test_symmetry_counts_are_the_catalogs():
    counts = {1: 0, 2: 0, 4: 0}
    for p in default_catalog():
        counts[len(set(p.yaw_classes))] += 1
    expected = (
        f"{counts[1]} have 4-fold symmetry, {counts[2]} have 2-fold symmetry and {counts[4]} none"
    )
    assert expected in _section(2)


def test_units_grid_camera_and_image_numbers_are_the_codes():
    s1, s5 = _section(1), _section(5)
    assert f"one stud pitch is {_g(STUD_PITCH)} LDU" in s1
    assert f"one plate is {_g(PLATE_HEIGHT)} LDU high" in s1
    assert f"{_g(2 * STUD_RADIUS)} LDU across and {_g(STUD_HEIGHT)} LDU high" in s1
    side = GRID_SHAPE[0]
    assert f"{side} × {side} × {side} booleans" in s5
    assert " × ".join(_g(v) for v in VOXEL_LDU) + " LDU" in s5
    assert " × ".join(_g(v) for v in GRID_SPAN_LDU) + " LDU" in s5
    assert "voxel ({}, {}, {})".format(*GRID_ORIGIN) in s5
    assert f"is {part_grid(default_catalog()['3005']).shape[0]}³" in s5
    manual = ManualConfig()
    assert manual.elevation == DEFAULT_ELEVATION and manual.azimuth == DEFAULT_AZIMUTH
    assert f"elevation {_g(DEFAULT_ELEVATION)}° and azimuth {_g(DEFAULT_AZIMUTH)}°" in s5
    assert f"{manual.image_size} × {manual.image_size} pixels by default" in s5
    crop = GenerateConfig().part_crop
    assert f"at {crop} × {crop}" in s5
    assert f"`ManualConfig.min_visible` = {_g(manual.min_visible)}" in s5


def test_manual_generator_numbers_are_the_codes():
    s6 = _section(6)
    m = ManualConfig()
    probs = ", ".join(f"{p:.2f}" for p in m.parts_per_step)
    assert f"1–{len(m.parts_per_step)} parts (probabilities {probs})" in s6
    steps = f"mean {_g(m.mean_steps)} and sd {_g(m.sd_steps)}, clipped to {m.min_steps}–"
    assert f"{steps}{m.max_steps} (`ManualConfig`; `--steps MIN-MAX`; at most {MAX_STEPS})" in s6
