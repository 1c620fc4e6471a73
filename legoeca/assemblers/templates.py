"""What a part looks like from the manual camera: surface samples that cover its silhouette.

A template is a set of points on the camera-facing surfaces of a part at one yaw (LDU, part
frame rotated by the yaw, origin at the pose origin), sampled evenly in the image plane, so
that counting image evidence at the projected points measures how well a placement explains
the picture. The camera is orthographic, so projecting a translated template is adding one
2-D offset: `Projection` holds that affine map.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from ..camera import Camera
from ..parts import Part
from ..parts.geometry import HALF, PLATE_HEIGHT

SPACING_LDU = 4.0  # one sample per this many LDU squared of projected area (side length)
MIN_POINTS, MAX_POINTS = 48, 480
EDGE_SPACING_LDU = 3.0  # one sample per this many LDU along a visible edge
MAX_EDGE_POINTS = 480
CREASE_DEG = 35.0  # the renderer draws a line where the surface turns by more than this
HALF_UNITS_LDU = np.array([HALF, PLATE_HEIGHT, HALF])  # (half stud, plate, half stud) in LDU


@dataclass(frozen=True)
class Projection:
    """The orthographic camera as an affine map: pixels = A @ p + b, depth = a_d @ p + b_d."""

    a: np.ndarray  # (2, 3)
    b: np.ndarray  # (2,)
    a_depth: np.ndarray  # (3,)
    b_depth: float

    @classmethod
    def of(cls, camera: Camera) -> Projection:
        basis = np.vstack([np.zeros(3), np.eye(3)])
        uv, d = camera.project(basis)
        return cls((uv[1:] - uv[0]).T.copy(), uv[0].copy(), d[1:] - d[0], float(d[0]))

    def pixels(self, points: np.ndarray) -> np.ndarray:
        return points @ self.a.T + self.b

    def depth(self, points: np.ndarray) -> np.ndarray:
        return points @ self.a_depth + self.b_depth


@dataclass(frozen=True)
class Template:
    """Camera-facing surface samples of one part at one yaw (LDU, relative to the pose)."""

    part_id: str
    yaw: int
    points: np.ndarray  # (N, 3) on camera-facing faces
    edges: np.ndarray  # (M, 3) on visible creases and silhouette edges
    keypoint: np.ndarray  # (3,) top centre, LDU


def build_template(part: Part, yaw: int, view_dir: np.ndarray, seed: int = 0) -> Template:
    """Sample the faces of `part` at `yaw` that face `view_dir` (towards the eye), evenly in
    the image plane (face weight = area x cosine), deterministically."""
    mesh: trimesh.Trimesh = part.mesh
    rot = _yaw_matrix(yaw)
    normals = mesh.face_normals @ rot.T
    facing = normals @ np.asarray(view_dir, float)
    weight = mesh.area_faces * np.clip(facing, 0.0, None)
    projected_area = float(weight.sum())
    count = int(np.clip(projected_area / SPACING_LDU**2, MIN_POINTS, MAX_POINTS))
    pts, _ = trimesh.sample.sample_surface(mesh, count, face_weight=weight, seed=seed)
    pts = np.asarray(pts, float) @ rot.T
    key = np.array(part.keypoint, float)
    edges = _edge_points(mesh, facing, seed) @ rot.T
    return Template(part.id, yaw, pts, edges, key)


def _edge_points(mesh: trimesh.Trimesh, facing: np.ndarray, seed: int) -> np.ndarray:
    """Points along the edges the manual draws as lines: creases with a camera-facing side,
    and silhouettes (one side facing the camera, the other away)."""
    f0, f1 = mesh.face_adjacency[:, 0], mesh.face_adjacency[:, 1]
    front0, front1 = facing[f0] > 1e-3, facing[f1] > 1e-3
    crease = mesh.face_adjacency_angles > np.radians(CREASE_DEG)
    keep = (crease & (front0 | front1)) | (front0 != front1)
    ends = mesh.vertices[mesh.face_adjacency_edges[keep]]  # (E, 2, 3)
    if not len(ends):
        return np.zeros((0, 3))
    lengths = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
    count = int(np.clip(lengths.sum() / EDGE_SPACING_LDU, 1, MAX_EDGE_POINTS))
    rng = np.random.default_rng(seed)
    which = rng.choice(len(ends), size=count, p=lengths / lengths.sum())
    t = rng.random(count)[:, None]
    return ends[which, 0] * (1 - t) + ends[which, 1] * t


def _yaw_matrix(yaw: int) -> np.ndarray:
    """The same rotation as `Pose.rotation` (local (x, z) -> (z, -x) per quarter turn)."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][yaw % 4]
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)
