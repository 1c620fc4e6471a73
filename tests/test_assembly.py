"""Validity rules (docs/reference/conventions.md §4), free connection points, pose equality,
sampling."""

import numpy as np
import pytest

from legoeca.assembly import Assembly, InvalidPlacement, Placement, Pose, pose_status
from legoeca.parts import default_catalog


def shape_with(*placements):
    return Assembly.from_placements([Placement(pid, Pose(*p), 4) for pid, p in placements])


def test_overlap_rejected():
    a = shape_with(("3001", (0, 0, 0, 0)))
    assert a.check("3005", Pose(0.5, 0, 0.5, 0)) == "overlaps the shape"


def test_floating_part_rejected():
    a = shape_with(("3001", (0, 0, 0, 0)))
    assert "floating" in a.check("3005", Pose(5, 6, 5, 0))


def test_part_locked_on_studs_accepted():
    a = shape_with(("3001", (0, 0, 0, 0)))
    assert a.check("3005", Pose(0.5, 3, 1.5, 0)) is None
    assert a.check("3003", Pose(0, 3, 1, 0)) is None


def test_half_stud_offset_on_a_two_wide_part_accepted():
    # a 1x2 plate's studs at z = +-0.5 go into the tubes of a 2x4 brick centred half a
    # stud off the plate's own lattice
    a = shape_with(("3023", (0, 0, 0, 0)))
    assert a.check("3001", Pose(0, 1, 0.5, 0)) is None
    a.add(Placement("3001", Pose(0, 1, 0.5, 0), 1))
    # and a 2x2 brick centred on a 1x1 brick's stud
    b = shape_with(("3005", (0, 0, 0, 0)))
    assert b.check("3003", Pose(0, 3, 0, 0)) is None


def test_touching_studs_without_lock_rejected():
    a = shape_with(("3001", (0, 0, 0, 0)))
    # a 1x1 brick centred between four studs sits on them without an anti-stud to meet them
    assert "does not lock" in a.check("3005", Pose(0, 3, 0, 0))
    # a 2x2 brick shifted half a stud leaves a stud under its wall
    assert "does not lock" in a.check("3003", Pose(0.5, 3, 1, 0))


def test_tile_gives_nothing_to_lock_onto():
    a = shape_with(("3001", (0, 0, 0, 0)), ("3068b", (0, 3, 1, 0)))
    assert "floating" in a.check("3005", Pose(0.5, 4, 0.5, 0))


def test_lock_from_under():
    # a 2x4 plate overhanging a 1x1 brick; a 1x1 plate can lock under the overhang
    a = shape_with(("3005", (0, 0, 0, 0)), ("3020", (0.5, 3, 1.5, 0)))
    free_anti = set(map(tuple, a.free_antistuds().tolist()))
    assert (0, 3, 0) not in free_anti  # used by the brick's stud
    assert (0, 3, 2) in free_anti  # half studs: (x=0, y=3, z=1)
    assert a.check("3024", Pose(0, 2, 1, 0)) is None
    assert "floating" in a.check("3024", Pose(0, 1, 1, 0))


def test_used_connection_points_stop_being_free():
    a = shape_with(("3001", (0, 0, 0, 0)))
    assert len(a.free_studs()) == 8
    a.add(Placement("3005", Pose(0.5, 3, 1.5, 0), 1))
    assert len(a.free_studs()) == 8  # one used, one new on top
    assert (1, 3, 3) not in set(map(tuple, a.free_studs().tolist()))
    assert (1, 6, 3) in set(map(tuple, a.free_studs().tolist()))


def test_add_raises_with_reason():
    a = shape_with(("3001", (0, 0, 0, 0)))
    with pytest.raises(InvalidPlacement, match="overlaps"):
        a.add(Placement("3001", Pose(0, 0, 0, 0), 1))


def test_pose_status_uses_symmetry():
    cat = default_catalog()
    gt = Pose(1, 3, 1, 0)
    assert pose_status(cat["3003"], Pose(1, 3, 1, 1), gt) == "correct"
    assert pose_status(cat["3001"], Pose(1, 3, 1, 2), gt) == "correct"
    assert pose_status(cat["3001"], Pose(1, 3, 1, 1), gt) == "rotation"
    assert pose_status(cat["3040b"], Pose(1, 3, 1, 2), gt) == "rotation"
    assert pose_status(cat["3040b"], Pose(1.5, 3, 1, 0), gt) == "position"
    assert pose_status(cat["3040b"], Pose(1.5, 3, 1, 1), gt) == "both"
    assert pose_status(cat["3005"], Pose(1, 4, 1, 0), gt) == "position"


def test_pose_rejects_off_lattice_values():
    with pytest.raises(ValueError):
        Pose(0.25, 0, 0, 0)


def test_occupancy_and_surface_points():
    a = shape_with(("3001", (0, 0, 0, 0)))
    occ = a.occupancy()
    assert occ.shape == (130, 130, 130) and occ.sum() == 192
    assert occ[65, 16, 65] and not occ[65, 22, 65]
    pts = a.surface_points(per_part=500, seed=1)
    assert pts.shape == (500, 3)
    assert np.array_equal(pts, a.surface_points(per_part=500, seed=1))
    assert pts[:, 1].min() >= 0 and pts[:, 1].max() <= 28.0 + 1e-6


def test_free_points_kept_up_to_date_equal_a_recount():
    """The free studs and anti-studs updated part by part equal a count from scratch, along
    real manuals and with unchecked, overlapping and out-of-grid parts mixed in."""
    import random

    from legoeca.manual import ManualConfig, generate_manual

    rng = random.Random(3)
    for seed in (0, 1, 2):
        m = generate_manual(seed, ManualConfig(min_steps=8, max_steps=10))
        shape = Assembly()
        shape.free_points()  # start keeping the sets
        placed = [p for step in m.steps for p in step.parts]
        for i, p in enumerate(placed):
            shape.add(p, check=False)
            if i % 3 == 0:  # an extra part anywhere: overlapping, floating, at the grid edge
                other = placed[rng.randrange(len(placed))]
                hx, y, hz = (rng.randrange(-70, 70), rng.randrange(0, 60), rng.randrange(-70, 70))
                shape.add(Placement(other.part_id, Pose.from_half(hx, y, hz, i % 4), 4), False)
            assert shape._free == shape._compute_free(), (seed, i)
    assert len(shape._free[0]) > 0 and len(shape._free[1]) > 0


def test_free_studs_come_sorted_as_tuples_sort():
    from legoeca.manual import ManualConfig, generate_manual

    m = generate_manual(4, ManualConfig(min_steps=6, max_steps=8))
    shape = Assembly()
    for step in m.steps:
        for p in step.parts:
            shape.add(p, check=False)
        studs, anti = shape._free_sets()
        assert shape.free_studs().tolist() == [list(t) for t in sorted(studs)]
        assert shape.free_antistuds().tolist() == [list(t) for t in sorted(anti)]
        assert shape.free_studs().dtype == np.int32
    assert Assembly().free_studs().shape == (0, 3)


def test_free_studs_by_height_follow_the_shape():
    """`check` reads the free studs of one height from a grouping made once per shape: it must
    follow every added part, in copies too."""
    from legoeca.manual import ManualConfig, generate_manual

    m = generate_manual(6, ManualConfig(min_steps=6, max_steps=8))
    shape = Assembly()
    for step in m.steps:
        for p in step.parts:
            before = shape.copy()
            shape.add(p, check=False)
            for s in (shape, before):
                free = s._free_sets()[0]
                for y in {t[1] for t in free} | {-1, 99}:
                    assert sorted(s._free_studs_at(y)) == sorted(t for t in free if t[1] == y)


@pytest.mark.slow
def test_check_many_equals_check_row_by_row():
    """The vectorised rules give `check`'s answer for every row: connection candidates along
    real manuals (valid and not) and random rows (below ground, outside the grid, overlapping,
    floating, resting on studs, hitting parts above)."""
    from legoeca.assemblers.lifting import connection_candidates
    from legoeca.manual import ManualConfig, generate_manual

    rng = np.random.default_rng(5)
    cat = default_catalog()
    reasons: set = set()
    for seed in (0, 1):
        m = generate_manual(seed, ManualConfig(min_steps=5, max_steps=6))
        shape = Assembly()
        for step in m.steps:
            for p in step.parts:
                part = cat[p.part_id]
                cands, _ = connection_candidates(shape, part, [0, 1, 2, 3])
                lo, hi = [-70, -2, -70, 0], [70, 30, 70, 4]
                rows = np.concatenate([cands, rng.integers(lo, hi, (200, 4))]).astype(np.int64)
                want = []
                for r in rows:
                    why = shape.check(p.part_id, Pose.from_half(*map(int, r)))
                    reasons.add(why)
                    want.append(why is None)
                assert shape.check_many(p.part_id, rows).tolist() == want
                shape.add(p, check=False)
    assert len(reasons) == 7, reasons  # None and all six reasons
    assert shape.check_many("3001", np.zeros((0, 4), int)).shape == (0,)
