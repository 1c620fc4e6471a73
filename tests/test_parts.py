"""The part catalog: the vocabulary, derived symmetry, voxels, and the `legoeca parts` JSON."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from legoeca.assembly import part_grid
from legoeca.cli import main
from legoeca.parts import UnknownPart, default_catalog


@pytest.fixture(scope="module")
def catalog():
    return default_catalog()


def test_vocabulary_has_the_72_ids_and_aliases(catalog):
    assert len(catalog) == 72
    assert catalog["3070"] is catalog["3070b"]
    assert catalog["6141"] is catalog["4073"]
    with pytest.raises(UnknownPart, match="9999"):
        catalog["9999"]


@pytest.mark.parametrize(
    "part_id, classes",
    [
        ("3005", (0, 0, 0, 0)),  # 1x1 brick: 4-fold
        ("3001", (0, 1, 0, 1)),  # 2x4 brick: 2-fold
        ("3003", (0, 0, 0, 0)),  # 2x2 brick: 4-fold
        ("3040b", (0, 1, 2, 3)),  # slope: none
        ("3039", (0, 1, 2, 3)),  # square slope: studs on one row break the symmetry
        ("2357", (0, 1, 2, 3)),  # corner brick
        ("2877", (0, 1, 2, 3)),  # grille: a 1x2 footprint, but grooves on one side
        ("87087", (0, 1, 2, 3)),  # 1x1 with a side stud
        ("3794a", (0, 1, 0, 1)),  # jumper 1x2
        ("4032a", (0, 0, 0, 0)),  # round 2x2
    ],
)
def test_symmetry_is_derived_from_geometry(catalog, part_id, classes):
    assert catalog[part_id].yaw_classes == classes


def test_connection_points_of_a_2x2_brick(catalog):
    p = catalog["3003"]
    assert sorted(map(tuple, p.studs.tolist())) == [(-1, 3, -1), (-1, 3, 1), (1, 3, -1), (1, 3, 1)]
    # four cells plus the tube in the middle
    assert (0, 0, 0) in set(map(tuple, p.antistuds.tolist()))
    assert len(p.antistuds) == 5


def test_voxel_indexing_of_a_2x4_brick(catalog):
    p = catalog["3001"]  # footprint 2 x 4 studs, 3 plates: 4 x 6 x 8 half cells
    assert len(p.voxels) == 4 * 6 * 8
    assert p.voxels.min(0).tolist() == [-2, 0, -4]
    assert p.voxels.max(0).tolist() == [1, 5, 3]
    g = part_grid(p)
    assert g.sum() == 192
    xs, ys, zs = np.nonzero(g)
    assert (xs.min(), xs.max(), ys.min(), ys.max(), zs.min(), zs.max()) == (30, 33, 16, 21, 28, 35)
    rotated = p.voxels_at(1)
    assert rotated.min(0).tolist() == [-4, 0, -2] and rotated.max(0).tolist() == [3, 5, 1]


def test_mesh_bounds_include_studs(catalog):
    lo, hi = catalog["3001"].mesh.bounds
    assert np.allclose(lo, [-20, 0, -40]) and np.allclose(hi, [20, 28, 40])
    lo, hi = catalog["3068b"].mesh.bounds  # a tile: no studs
    assert np.allclose(hi, [20, 8, 20])


def test_parts_json_fields():
    result = CliRunner().invoke(main, ["parts", "--format", "json"])
    assert result.exit_code == 0, result.output
    records = json.loads(result.output)
    assert len(records) == 72
    by_id = {r["id"]: r for r in records}
    r = by_id["3001"]
    assert r["kind"] == "brick" and r["footprint"] == [2, 4] and r["height_plates"] == 3
    assert r["yaw_classes"] == [0, 1, 0, 1]
    assert r["bbox_ldu"] == {"min": [-20.0, 0.0, -40.0], "max": [20.0, 28.0, 40.0]}
    kinds = {r["kind"] for r in records}
    assert {"brick", "plate", "tile", "round", "slope", "jumper", "corner"} <= kinds


def test_parts_table_lists_every_part():
    result = CliRunner().invoke(main, ["parts"])
    assert result.exit_code == 0
    assert "72 parts" in result.output and "Brick 2 x 4" in result.output
