"""Poses on the LEGO lattice and the assembly (shape) that accepts or rejects placements.

A pose is x, z in studs (half-stud steps), y in plates, yaw index 0-3
(docs/reference/conventions.md §1, §3).
Validity follows docs/reference/conventions.md §4; the occupancy grid is the 130³ half-cell grid of
docs/reference/conventions.md §5.
`pose_status` is the one pose comparison that labels and metrics use.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .parts import Catalog, Part, default_catalog
from .parts.geometry import HALF, PLATE_HEIGHT

__all__ = [
    "GRID_ORIGIN",
    "GRID_SHAPE",
    "GRID_SPAN_LDU",
    "STATUSES",
    "VOXEL_LDU",
    "Assembly",
    "InvalidPlacement",
    "Placement",
    "Pose",
    "part_grid",
    "pose_status",
    "same_pose",
]

#: the occupancy grid's cells (x, y, z): half cells, docs/reference/conventions.md §5
GRID_SHAPE = (130, 130, 130)
GRID_ORIGIN = np.array([65, 16, 65], dtype=np.int32)  # voxel index of the world origin
#: one grid cell's size in LDU (half a stud, half a plate, half a stud)
VOXEL_LDU = np.array([10.0, 4.0, 10.0])
#: the whole grid's size in LDU
GRID_SPAN_LDU = np.array([1300.0, 520.0, 1300.0])
#: a part's four labels, in their label-code order: `pose_status`'s answers
STATUSES = ("correct", "position", "rotation", "both")


@dataclass(frozen=True, order=True)
class Pose:
    """A lattice pose: x, z in studs (multiples of 0.5), y in plates, yaw in quarter turns."""

    x: float
    y: int
    z: float
    yaw: int

    def __post_init__(self) -> None:
        if (2 * self.x) % 1 or (2 * self.z) % 1:
            raise ValueError(f"pose x/z must be multiples of 0.5 stud, got {self}")
        object.__setattr__(self, "x", float(self.x))
        object.__setattr__(self, "z", float(self.z))
        object.__setattr__(self, "y", int(self.y))
        object.__setattr__(self, "yaw", int(self.yaw) % 4)

    @property
    def half(self) -> tuple[int, int, int]:
        """Position as integer (half studs, plates, half studs)."""
        return int(round(2 * self.x)), self.y, int(round(2 * self.z))

    @classmethod
    def from_half(cls, hx: int, y: int, hz: int, yaw: int) -> Pose:
        return cls(hx / 2, y, hz / 2, yaw)

    def translation_ldu(self) -> np.ndarray:
        return np.array([self.x * 2 * HALF, self.y * PLATE_HEIGHT, self.z * 2 * HALF])

    def rotation(self) -> np.ndarray:
        """3x3 rotation about +y by yaw x 90 degrees (maps local (x, z) to (z, -x) per step)."""
        c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][self.yaw]
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)

    def transform(self) -> np.ndarray:
        """4x4 part-to-world transform in LDU."""
        t = np.eye(4)
        t[:3, :3] = self.rotation()
        t[:3, 3] = self.translation_ldu()
        return t

    def to_list(self) -> list:
        return [self.x, self.y, self.z, self.yaw]

    @classmethod
    def from_list(cls, v) -> Pose:
        return cls(float(v[0]), int(v[1]), float(v[2]), int(v[3]))


def pose_status(part: Part, predicted: Pose, truth: Pose) -> str:
    """docs/reference/conventions.md §6: `position` if the keypoint moved at all on the lattice,
    `rotation` if the yaw is not equivalent under the part's symmetry, `both`, or `correct`."""
    wrong_pos = predicted.half != truth.half
    wrong_rot = not part.yaws_equivalent(predicted.yaw, truth.yaw)
    return STATUSES[int(wrong_pos) + 2 * int(wrong_rot)]


def same_pose(part: Part, a: Pose, b: Pose) -> bool:
    """Exact lattice position and symmetry-equivalent yaw."""
    return pose_status(part, a, b) == "correct"


@dataclass(frozen=True)
class Placement:
    """One part of an assembly: its LDraw id, pose and LDraw colour code."""

    part_id: str
    pose: Pose
    color: int

    def to_dict(self) -> dict:
        return {"part": self.part_id, "pose": self.pose.to_list(), "color": self.color}

    @classmethod
    def from_dict(cls, d: dict) -> Placement:
        return cls(str(d["part"]), Pose.from_list(d["pose"]), int(d["color"]))


class InvalidPlacement(ValueError):
    """A placement that breaks the validity rules of docs/reference/conventions.md §4."""


def _flat(cells: np.ndarray) -> np.ndarray:
    """Integer keys of grid indices (..., 3), for fast membership tests."""
    c = cells.astype(np.int64)
    return (c[..., 0] * 1000 + c[..., 1]) * 1000 + c[..., 2]


def _sorted_rows(rows: np.ndarray) -> np.ndarray:
    """Distinct (M, 3) rows in lexicographic order (the order `sorted` gives their tuples)."""
    return rows[np.lexsort((rows[:, 2], rows[:, 1], rows[:, 0]))]


_UNDER = np.array([[0, 0], [0, 1], [1, 0], [1, 1]])  # stud offsets that poke into a cell


def _point_keys(points: np.ndarray) -> np.ndarray:
    """One int64 per connection point (..., 3), equal for equal points (within +-2^20)."""
    k = np.asarray(points, np.int64) + (1 << 20)
    return (k[..., 0] << 42) | (k[..., 1] << 21) | k[..., 2]


def _key(points: np.ndarray) -> set[tuple[int, int, int]]:
    return {(int(a), int(b), int(c)) for a, b, c in points}


class Assembly:
    """A shape: placed parts, their occupancy, and the free studs and anti-studs left."""

    def __init__(self, catalog: Catalog | None = None) -> None:
        self.catalog = catalog or default_catalog()
        self.placements: list[Placement] = []
        self.grid = np.zeros(GRID_SHAPE, dtype=bool)
        self._voxels: list[np.ndarray] = []  # in-grid voxels, one array per placement
        self._studs: list[np.ndarray] = []  # world connection points, one array per placement
        self._anti: list[np.ndarray] = []
        self._free: tuple[set, set] | None = None
        self._stud_layers: dict[int, list] | None = None  # free studs by height, for `check`

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_placements(
        cls, placements, catalog: Catalog | None = None, check: bool = True
    ) -> Assembly:
        shape = cls(catalog)
        for p in placements:
            shape.add(p, check=check)
        return shape

    def copy(self) -> Assembly:
        other = Assembly.__new__(Assembly)
        other.catalog = self.catalog
        other.placements = list(self.placements)
        other.grid = self.grid.copy()
        other._voxels = list(self._voxels)
        other._studs = list(self._studs)
        other._anti = list(self._anti)
        other._free = None if self._free is None else (set(self._free[0]), set(self._free[1]))
        other._stud_layers = self._stud_layers  # never changed in place, only replaced
        return other

    def __len__(self) -> int:
        return len(self.placements)

    # ------------------------------------------------------------------ geometry
    def part_voxels(self, part: Part, pose: Pose) -> np.ndarray:
        """Grid indices (N, 3) of a part's body at a pose (may fall outside the grid)."""
        hx, y, hz = pose.half
        return part.voxels_at(pose.yaw).astype(np.int32) + GRID_ORIGIN + (hx, 2 * y, hz)

    @staticmethod
    def part_points(points: np.ndarray, pose: Pose) -> np.ndarray:
        hx, y, hz = pose.half
        return points.astype(np.int32) + (hx, y, hz)

    def _occupied_any(self, cells: np.ndarray) -> np.ndarray:
        """For each row of (M, 4, 3) grid indices: is any in-grid cell occupied."""
        inside = np.all((cells >= 0) & (cells < GRID_SHAPE[0]), axis=-1)
        c = np.clip(cells, 0, GRID_SHAPE[0] - 1)
        return np.any(self.grid[c[..., 0], c[..., 1], c[..., 2]] & inside, axis=-1)

    @staticmethod
    def _stud_cells(points: np.ndarray, layer_offset: int) -> np.ndarray:
        """The 2x2 voxels a stud-sized connection point touches, at `2y + layer_offset`."""
        base = points.astype(np.int32) * (1, 2, 1) + GRID_ORIGIN + (0, layer_offset, 0)
        d = np.array([[-1, 0, -1], [-1, 0, 0], [0, 0, -1], [0, 0, 0]], dtype=np.int32)
        return base[:, None, :] + d[None, :, :]

    def _compute_free(self) -> tuple[set, set]:
        studs = [s for s in self._studs if len(s)]
        anti = [a for a in self._anti if len(a)]
        free_s: set = set()
        free_a: set = set()
        if studs:
            s = np.concatenate(studs)
            free_s = _key(s[~self._occupied_any(self._stud_cells(s, 0))])
        if anti:
            a = np.concatenate(anti)
            a = a[a[:, 1] > 0]  # anti-studs on the ground are not free
            if len(a):
                free_a = _key(a[~self._occupied_any(self._stud_cells(a, -1))])
        return free_s, free_a

    def _free_sets(self) -> tuple[set, set]:
        if self._free is None:
            self._free = self._compute_free()
        return self._free

    def _free_studs_at(self, y: int) -> list[tuple[int, int, int]]:
        """The free studs at height `y` (plates): the free studs grouped by height once per
        shape, since the validity checks of one search all read the same shape."""
        if self._stud_layers is None:
            layers: dict[int, list] = {}
            for s in self._free_sets()[0]:
                layers.setdefault(s[1], []).append(s)
            self._stud_layers = layers
        return self._stud_layers.get(y, [])

    def free_studs(self) -> np.ndarray:
        """Free studs (M, 3) as (half studs, plates, half studs), sorted."""
        return _sorted_rows(self.free_points()[0])

    def free_antistuds(self) -> np.ndarray:
        """Free anti-studs (M, 3) as (half studs, plates, half studs), sorted."""
        return _sorted_rows(self.free_points()[1])

    def free_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Free studs and free anti-studs, (M, 3) int32 each, in no particular order: for
        callers that sort or count what they derive from them (the cheap way to read them)."""
        return tuple(  # type: ignore[return-value]
            np.fromiter(itertools.chain.from_iterable(s), np.int32, 3 * len(s)).reshape(-1, 3)
            for s in self._free_sets()
        )

    # ------------------------------------------------------------------ validity
    def check(self, part_id: str, pose: Pose) -> str | None:
        """Why the part cannot go at this pose (None if it can):
        docs/reference/conventions.md §4."""
        part = self.catalog[part_id]
        if pose.y < 0:
            return "below the ground"
        vox = self.part_voxels(part, pose)
        if np.any(vox < 0) or np.any(vox >= GRID_SHAPE[0]):
            return "outside the 130³ grid"
        if self.grid[vox[:, 0], vox[:, 1], vox[:, 2]].any():
            return "overlaps the shape"
        free_s, free_a = self._free_sets()
        anti = self.part_points(part.antistuds_at(pose.yaw), pose)
        stud = self.part_points(part.studs_at(pose.yaw), pose)
        anti_k, stud_k = _key(anti), _key(stud)
        # studs of the shape poking into the new part's underside must meet its anti-studs
        under = np.array(
            [s for s in self._free_studs_at(pose.y) if s not in anti_k], dtype=np.int32
        ).reshape(-1, 3)
        if len(under):
            own = np.isin(_flat(self._stud_cells(under, 0)), _flat(vox))
            if own.any():
                return "rests on studs it does not lock onto"
        # the new part's studs poking into a part above must meet that part's anti-studs
        if len(stud):
            blocked = self._occupied_any(self._stud_cells(stud, 0))
            for row in stud[blocked]:
                if tuple(int(v) for v in row) not in free_a:
                    return "its studs hit a part above without locking"
        locked = bool(anti_k & free_s) or bool(stud_k & free_a)
        if not locked and pose.y != 0:
            return "floating: locks to nothing"
        return None

    def check_many(self, part_id: str, rows: np.ndarray) -> np.ndarray:
        """`check(part_id, pose) is None` for many lattice rows (N, 4) (hx, y, hz, yaw) at
        once, as a bool array (N,): the same rules, vectorised per yaw."""
        part = self.catalog[part_id]
        rows = np.asarray(rows, np.int64).reshape(-1, 4)
        ok = rows[:, 1] >= 0
        free_s, free_a = (_point_keys(p) for p in self.free_points())
        for yaw in np.unique(rows[:, 3]):
            at = np.flatnonzero(rows[:, 3] == yaw)
            ok[at] &= self._valid_at(part, int(yaw), rows[at, :3], free_s, free_a)
        return ok

    def blocked_many(self, part_id: str, rows: np.ndarray) -> np.ndarray:
        """Rows (N, 4) `check` refuses first: below the ground, outside the grid, overlapping."""
        rows = np.asarray(rows, np.int64).reshape(-1, 4)
        out = rows[:, 1] < 0
        for yaw in np.unique(rows[:, 3]):
            at = np.flatnonzero(rows[:, 3] == yaw)
            vox = self.catalog[part_id].voxels_at(int(yaw)).astype(np.int64)
            out[at] |= ~self._fits(vox, rows[at, :3])
        return out

    def _fits(self, vox: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Whether voxels `vox` moved by each translation of t (M, 3) stay in the grid, free."""
        cells = vox[None] + (GRID_ORIGIN + t * (1, 2, 1))[:, None]
        ok = ((cells >= 0) & (cells < GRID_SHAPE[0])).all((1, 2))
        c = np.clip(cells, 0, GRID_SHAPE[0] - 1)
        return ok & ~self.grid[c[..., 0], c[..., 1], c[..., 2]].any(1)

    def _valid_at(
        self, part: Part, yaw: int, t: np.ndarray, free_s: np.ndarray, free_a: np.ndarray
    ) -> np.ndarray:
        """`check_many` for translations t (M, 3) (half studs, plates, half studs) at one yaw;
        `free_s`, `free_a` are the free points' `_point_keys`."""
        vox = part.voxels_at(yaw).astype(np.int64)
        ok = self._fits(vox, t)
        anti, stud = part.antistuds_at(yaw).astype(np.int64), part.studs_at(yaw).astype(np.int64)
        # a free stud at the part's height under its bottom layer must meet an anti-stud: the
        # stud at (x, z) relative to the pose pokes into the bottom layer's cells x-1..x, z-1..z
        bottom = vox[vox[:, 1] == 0][:, [0, 2]]
        under = np.unique((bottom[:, None] + _UNDER).reshape(-1, 2), axis=0)
        met = anti[anti[:, 1] == 0][:, [0, 2]]
        under = under[~(under[:, None] == met[None]).all(-1).any(1)] if len(met) else under
        if len(under):
            at = np.stack(
                [
                    t[:, None, 0] + under[None, :, 0],
                    np.broadcast_to(t[:, None, 1], (len(t), len(under))),
                    t[:, None, 2] + under[None, :, 1],
                ],
                -1,
            )
            ok &= ~np.isin(_point_keys(at), free_s).any(1)
        locked = t[:, 1] == 0
        if len(anti):
            locked |= np.isin(_point_keys(anti[None] + t[:, None]), free_s).any(1)
        if len(stud):
            # its studs poking into a part above must meet that part's free anti-studs
            points = stud[None] + t[:, None]
            blocked = self._occupied_any(self._stud_cells(points.reshape(-1, 3), 0))
            keys = _point_keys(points)
            on_free = np.isin(keys, free_a)
            ok &= ~(blocked.reshape(on_free.shape) & ~on_free).any(1)
            locked |= on_free.any(1)
        return ok & locked

    def can_place(self, part_id: str, pose: Pose) -> bool:
        return self.check(part_id, pose) is None

    def add(self, placement: Placement, check: bool = True) -> None:
        """Place a part; raises InvalidPlacement (with the reason) if the rules forbid it."""
        if check:
            reason = self.check(placement.part_id, placement.pose)
            if reason:
                raise InvalidPlacement(f"{placement.part_id} at {placement.pose}: {reason}")
        part = self.catalog[placement.part_id]
        vox = self.part_voxels(part, placement.pose)
        inside = np.all((vox >= 0) & (vox < GRID_SHAPE[0]), axis=1)
        vox = vox[inside]
        self.grid[vox[:, 0], vox[:, 1], vox[:, 2]] = True
        self.placements.append(placement)
        self._voxels.append(vox)
        studs = self.part_points(part.studs_at(placement.pose.yaw), placement.pose)
        anti = self.part_points(part.antistuds_at(placement.pose.yaw), placement.pose)
        self._studs.append(studs)
        self._anti.append(anti)
        self._stud_layers = None
        if self._free is not None:
            self._update_free(vox, studs, anti)

    def _update_free(self, vox: np.ndarray, studs: np.ndarray, anti: np.ndarray) -> None:
        """The free sets after a part with in-grid voxels `vox` and connection points `studs`,
        `anti` joined the grid: what `_compute_free` would give, found from the new part alone
        (occupancy only grows, so a point stops being free only where the new voxels cover one
        of its cells, and only the new part's own points can become free)."""
        free_s, free_a = self._free
        if len(vox):
            # the points whose 2x2 cells (see `_stud_cells`) hold one of the new voxels
            o = GRID_ORIGIN.astype(np.int64)
            x = vox[:, 0].astype(np.int64)[:, None] + (0, 1, 0, 1) - o[0]
            z = vox[:, 2].astype(np.int64)[:, None] + (0, 0, 1, 1) - o[2]
            layer = vox[:, 1].astype(np.int64) - o[1]
            for free, lifted in ((free_s, layer), (free_a, layer + 1)):
                even = lifted % 2 == 0
                y = np.broadcast_to((lifted // 2)[:, None], x.shape)
                free -= _key(np.stack([x[even], y[even], z[even]], -1).reshape(-1, 3))
        if len(studs):
            free_s |= _key(studs[~self._occupied_any(self._stud_cells(studs, 0))])
        a = anti[anti[:, 1] > 0] if len(anti) else anti
        if len(a):
            free_a |= _key(a[~self._occupied_any(self._stud_cells(a, -1))])

    # ------------------------------------------------------------------ outputs
    def occupied_voxels(self) -> np.ndarray:
        """Grid indices (N, 3) of every occupied voxel (each once: parts never overlap)."""
        if not self._voxels:
            return np.zeros((0, 3), dtype=np.int32)
        return np.concatenate(self._voxels)

    def occupancy(self) -> np.ndarray:
        """The 130³ boolean occupancy grid (a copy)."""
        return self.grid.copy()

    def vertices_ldu(self) -> np.ndarray:
        """Every part mesh's vertices in world LDU (what a camera must frame)."""
        if not self.placements:
            return np.array([[-20.0, 0.0, -20.0], [20.0, 24.0, 20.0]])
        return np.concatenate(
            [
                self.catalog[p.part_id].mesh.vertices @ p.pose.rotation().T
                + p.pose.translation_ldu()
                for p in self.placements
            ]
        )

    def surface_points(self, per_part: int = 10_000, seed: int = 0) -> np.ndarray:
        """Points sampled on every part's surface (LDU), seeded; for Chamfer distance."""
        import trimesh

        out = []
        for i, p in enumerate(self.placements):
            mesh = self.catalog[p.part_id].mesh
            pts, _ = trimesh.sample.sample_surface(mesh, per_part, seed=seed + i)
            out.append(pts @ p.pose.rotation().T + p.pose.translation_ldu())
        return np.concatenate(out) if out else np.zeros((0, 3))


def part_grid(part: Part, yaw: int = 0) -> np.ndarray:
    """A part's own voxels in a 65³ grid (docs/reference/conventions.md §5): same voxel size and y
    origin (16) as the shape grid, centred on the part in x and z (origin at index 32)."""
    g = np.zeros((65, 65, 65), dtype=bool)
    v = part.voxels_at(yaw).astype(np.int32) + (32, 16, 32)
    keep = np.all((v >= 0) & (v < 65), axis=1)
    v = v[keep]
    g[v[:, 0], v[:, 1], v[:, 2]] = True
    return g
