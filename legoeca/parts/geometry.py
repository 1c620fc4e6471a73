"""Procedural geometry of a part: occupancy voxels, connection points, a mesh, and symmetry.

Local frame at yaw 0, origin at the bottom centre of the footprint, y up
(docs/reference/conventions.md §1).
Voxels are half cells (10 x 4 x 10 LDU, docs/reference/conventions.md §5) indexed so voxel (i, j, k)
spans [10i, 10i+10) x [4j, 4j+4) x [10k, 10k+10) LDU. Connection points are integer triples
(half-studs along x, plates along y, half-studs along z).
"""

from __future__ import annotations

import numpy as np
import trimesh

from .specs import PartSpec

STUD_PITCH = 20.0  # LDU
PLATE_HEIGHT = 8.0  # LDU
STUD_RADIUS = 6.0
STUD_HEIGHT = 4.0
HALF = 10.0  # LDU per half stud (one voxel along x and z)
ROUND_SHAPES = ("round", "cone")


def cell_centres(n: int) -> list[int]:
    """Centres of n cells along an axis, in half studs (n=2 -> [-1, 1])."""
    return [2 * a - n + 1 for a in range(n)]


def _column_profile(spec: PartSpec) -> list[tuple[int, int]]:
    """(bottom layer, top layer) of each voxel column along x, for profiled parts."""
    nx, top = spec.footprint[0], 2 * spec.height
    cols = 2 * nx
    flat = 2 if spec.studs and spec.shape in ("slope", "inverted_slope") else 0
    out = []
    for c in range(cols):
        if c < flat:
            out.append((0, top))
            continue
        t = (c - flat + 0.5) / (cols - flat)
        if spec.shape == "slope":
            out.append((0, max(1, round(top * (1 - t)))))
        elif spec.shape == "inverted_slope":
            out.append((min(top - 2, round((top - 2) * t + 0.5)), top))
        elif spec.shape == "curved":
            out.append((0, max(1, round(top * np.sqrt(max(0.0, 1 - t * t))))))
        elif spec.shape == "double_curved":
            out.append((0, max(1, round(top * (1 - t) ** 2))))
        else:
            raise ValueError(f"no profile for shape {spec.shape!r}")
    return out


def voxels(spec: PartSpec) -> np.ndarray:
    """Occupied voxels (N, 3) of the part's body (studs excluded), local, yaw 0."""
    nx, nz = spec.footprint
    top = 2 * spec.height
    out: list[tuple[int, int, int]] = []
    for i in range(-nx, nx):
        for k in range(-nz, nz):
            if spec.shape in ("slope", "inverted_slope", "curved", "double_curved"):
                lo, hi = _column_profile(spec)[i + nx]
            else:
                lo, hi = 0, top
            for j in range(lo, hi):
                if _keeps(spec, i, j, k):
                    out.append((i, j, k))
    return np.array(out, dtype=np.int16)


def _keeps(spec: PartSpec, i: int, j: int, k: int) -> bool:
    """Shape-specific carving of the footprint box."""
    if spec.shape == "corner":
        return not (i >= 0 and k >= 0)
    if spec.shape in ROUND_SHAPES:
        r = spec.footprint[0] * HALF
        return ((i + 0.5) * HALF) ** 2 + ((k + 0.5) * HALF) ** 2 <= r * r + 1e-9
    if spec.shape == "panel":
        return j < 2 or i == -1 or k == -1
    if spec.shape == "grille":
        return i < 0 or j not in (1, 3)
    return True


def _bottom_cells(spec: PartSpec, vox: np.ndarray) -> set[tuple[int, int]]:
    """Cells (centre in half studs) whose whole underside is solid at layer 0."""
    nx, nz = spec.footprint
    if spec.shape in ROUND_SHAPES:  # the carved corners still carry a stud's worth of plastic
        return {(cx, cz) for cx in cell_centres(nx) for cz in cell_centres(nz)}
    base = {(int(i), int(k)) for i, j, k in vox if j == 0}
    return {
        (cx, cz)
        for cx in cell_centres(nx)
        for cz in cell_centres(nz)
        if all((cx + dx, cz + dz) in base for dx in (-1, 0) for dz in (-1, 0))
    }


def studs(spec: PartSpec, vox: np.ndarray) -> np.ndarray:
    """Top connection points (S, 3): one per full-height top cell; jumpers have one centred."""
    top = spec.height
    if not spec.studs:
        return np.zeros((0, 3), dtype=np.int16)
    if spec.shape == "jumper":
        return np.array([(0, top, 0)], dtype=np.int16)
    nx, nz = spec.footprint
    if spec.shape in ROUND_SHAPES:
        return np.array(
            [(cx, top, cz) for cx in cell_centres(nx) for cz in cell_centres(nz)], dtype=np.int16
        )
    tops = {(int(i), int(k)) for i, j, k in vox if j == 2 * top - 1}
    pts = [
        (cx, top, cz)
        for cx in cell_centres(nx)
        for cz in cell_centres(nz)
        if all((cx + dx, cz + dz) in tops for dx in (-1, 0) for dz in (-1, 0))
    ]
    return np.array(pts, dtype=np.int16).reshape(-1, 3)


def antistuds(spec: PartSpec, vox: np.ndarray) -> np.ndarray:
    """Bottom connection points (A, 3): one per solid bottom cell plus tubes between 2x2 cells."""
    cells = _bottom_cells(spec, vox)
    pts = {(cx, 0, cz) for cx, cz in cells}
    nx, nz = spec.footprint
    if nx >= 2 and nz >= 2:
        for cx in cell_centres(nx)[:-1]:
            for cz in cell_centres(nz)[:-1]:
                around = [(cx + dx, cz + dz) for dx in (0, 2) for dz in (0, 2)]
                if all(c in cells for c in around):
                    pts.add((cx + 1, 0, cz + 1))
    return np.array(sorted(pts), dtype=np.int16).reshape(-1, 3)


def side_points(spec: PartSpec) -> np.ndarray:
    """Side connection points (not used for locking, but they break symmetry)."""
    if spec.shape == "side_stud":
        return np.array([(spec.footprint[0], spec.height, 0)], dtype=np.int16)
    return np.zeros((0, 3), dtype=np.int16)


def rotate_points(pts: np.ndarray, yaw: int) -> np.ndarray:
    """Rotate half-stud points about +y by yaw x 90 degrees: (x, z) -> (z, -x) per step."""
    out = np.array(pts, dtype=np.int16, copy=True).reshape(-1, 3)
    for _ in range(yaw % 4):
        out = np.stack([out[:, 2], out[:, 1], -out[:, 0]], axis=1)
    return out


def rotate_voxels(vox: np.ndarray, yaw: int) -> np.ndarray:
    """Rotate voxel indices about +y (through voxel centres, so the set stays a voxel set)."""
    c = np.array(vox, dtype=np.int16).reshape(-1, 3).copy()
    c[:, 0] = 2 * c[:, 0] + 1
    c[:, 2] = 2 * c[:, 2] + 1
    r = rotate_points(c, yaw)
    r[:, 0] = (r[:, 0] - 1) // 2
    r[:, 2] = (r[:, 2] - 1) // 2
    return r


def yaw_classes(vox: np.ndarray, stud: np.ndarray, anti: np.ndarray, side: np.ndarray) -> tuple:
    """Equivalence class of each yaw: equal ints mean the rotated part is the same geometry."""

    def signature(yaw: int) -> frozenset:
        return frozenset(
            [("v", *map(int, p)) for p in rotate_voxels(vox, yaw)]
            + [("s", *map(int, p)) for p in rotate_points(stud, yaw)]
            + [("a", *map(int, p)) for p in rotate_points(anti, yaw)]
            + [("x", *map(int, p)) for p in rotate_points(side, yaw)]
        )

    sigs = [signature(y) for y in range(4)]
    return tuple(next(c for c in range(4) if sigs[c] == sigs[y]) for y in range(4))


# ---------------------------------------------------------------- meshes (LDU)


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    box = trimesh.creation.box(extents=hi_a - lo_a)
    box.apply_translation((lo_a + hi_a) / 2)
    return box


def _hull(points: list[tuple[float, float, float]]) -> trimesh.Trimesh:
    return trimesh.convex.convex_hull(np.asarray(points, dtype=float))


def _cylinder(
    radius: float, y0: float, y1: float, x: float = 0.0, z: float = 0.0, sections: int = 16
) -> trimesh.Trimesh:
    cyl = trimesh.creation.cylinder(radius=radius, height=y1 - y0, sections=sections)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    cyl.apply_translation((x, (y0 + y1) / 2, z))
    return cyl


def _body_mesh(spec: PartSpec, vox: np.ndarray) -> list[trimesh.Trimesh]:
    nx, nz = spec.footprint
    hx, hz, top = nx * HALF, nz * HALF, spec.height * PLATE_HEIGHT
    if spec.shape in ("box", "jumper", "side_stud"):
        return [_box((-hx, 0, -hz), (hx, top, hz))]
    if spec.shape == "corner":
        return [_box((-hx, 0, -hz), (0, top, hz)), _box((0, 0, -hz), (hx, top, 0))]
    if spec.shape == "round":
        return [_cylinder(hx, 0, top, sections=24)]
    if spec.shape == "cone":
        ring = [(np.cos(a), np.sin(a)) for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)]
        pts = [(hx * c, 0, hx * s) for c, s in ring] + [
            (hx * c, PLATE_HEIGHT, hx * s) for c, s in ring
        ]
        pts += [(0.6 * hx * c, top, 0.6 * hx * s) for c, s in ring]
        return [_hull(pts)]
    if spec.shape == "panel":
        return [
            _box((-hx, 0, -hz), (hx, 2 * 4.0, hz)),
            _box((-hx, 0, -hz), (-hx + 2, top, hz)),
            _box((-hx, 0, -hz), (hx, top, -hz + 2)),
        ]
    if spec.shape == "grille":
        parts = [_box((-hx, 0, -hz), (0, top, hz))]
        for j0, j1 in ((0, 1), (2, 3), (4, 6)):
            parts.append(_box((0, j0 * 4.0, -hz), (hx - 1, j1 * 4.0, hz)))
        return parts
    if spec.shape in ("slope", "inverted_slope", "curved"):
        prof = _column_profile(spec)
        xs = [(-nx + c) * HALF for c in range(2 * nx + 1)]
        if spec.shape == "inverted_slope":
            lows = [prof[0][0] * 4.0] + [lo * 4.0 for lo, _ in prof]
            outline = [(xs[0], top), (xs[-1], top), (xs[-1], lows[-1])]
            outline += [(xs[2] if spec.studs else xs[0], 0.0), (xs[0], 0.0)]
        else:
            heights = [prof[0][1] * 4.0] + [hi * 4.0 for _, hi in prof]
            outline = [(xs[0], 0.0), (xs[-1], 0.0)]
            if spec.shape == "curved":
                ts = np.linspace(1, 0, 8)
                outline += [
                    (xs[0] + (xs[-1] - xs[0]) * t, top * np.sqrt(1 - t * t) + 1e-3) for t in ts
                ]
            else:
                flat_end = xs[2] if spec.studs else xs[0]
                outline += [(xs[-1], min(4.0, heights[-1])), (flat_end, top), (xs[0], top)]
        return [_hull([(x, y, z) for x, y in outline for z in (-hz, hz)])]
    # stepped bodies (double curved): one box per voxel column along x
    prof = _column_profile(spec)
    return [
        _box(((-nx + c) * HALF, lo * 4.0, -hz), ((-nx + c + 1) * HALF, hi * 4.0, hz))
        for c, (lo, hi) in enumerate(prof)
    ]


def mesh(spec: PartSpec, vox: np.ndarray, stud: np.ndarray, side: np.ndarray) -> trimesh.Trimesh:
    """A renderable triangle mesh of the part in LDU (studs 12 across, 4 high)."""
    pieces = _body_mesh(spec, vox)
    for sx, sy, sz in stud:
        y0 = sy * PLATE_HEIGHT
        pieces.append(_cylinder(STUD_RADIUS, y0, y0 + STUD_HEIGHT, sx * HALF, sz * HALF))
    for px, py, pz in side:
        cyl = _cylinder(STUD_RADIUS, 0, STUD_HEIGHT)
        cyl.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [0, 0, 1]))
        cyl.apply_translation((px * HALF, py * PLATE_HEIGHT / 2, pz * HALF))
        pieces.append(cyl)
    out = trimesh.util.concatenate(pieces)
    out.merge_vertices()
    return out
