"""The manual camera: orthographic, looking at the model from an elevation and an azimuth.

One definition serves the renderer (as an OpenGL camera pose) and the assembler (as a numpy
projection), so what the assembler lifts is exactly what the renderer drew.
World units are LDU with y up (docs/reference/conventions.md §1).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from functools import cached_property

import numpy as np

__all__ = ["DEFAULT_AZIMUTH", "DEFAULT_ELEVATION", "DEFAULT_SIZE", "Camera"]

#: the manual camera's default view (degrees) and image size (pixels)
DEFAULT_ELEVATION = 30.0
DEFAULT_AZIMUTH = 225.0
DEFAULT_SIZE = 512


@dataclass(frozen=True)
class Camera:
    """Orthographic camera: `target` (LDU) seen from (`elevation`, `azimuth`) degrees.

    `half_extent` is the half-width of the view in LDU (pyrender's xmag = ymag); the image
    is `width` x `height` pixels, square pixels assumed (width == height by default).
    """

    target: tuple[float, float, float]
    half_extent: float
    elevation: float = DEFAULT_ELEVATION
    azimuth: float = DEFAULT_AZIMUTH
    width: int = DEFAULT_SIZE
    height: int = DEFAULT_SIZE
    distance: float = 4000.0

    @property
    def direction(self) -> np.ndarray:
        """Unit vector from the target towards the eye."""
        el, az = np.radians(self.elevation), np.radians(self.azimuth)
        return np.array([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)])

    def pose(self) -> np.ndarray:
        """Camera-to-world 4x4 (OpenGL: the camera looks down its -z, +y is up)."""
        back = self.direction
        right = np.cross([0.0, 1.0, 0.0], back)
        right /= np.linalg.norm(right)
        up = np.cross(back, right)
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = right, up, back
        pose[:3, 3] = np.asarray(self.target, dtype=float) + self.distance * back
        return pose

    def view(self) -> np.ndarray:
        """World-to-camera 4x4 (computed once per camera; do not modify it)."""
        return self._view

    @cached_property
    def _view(self) -> np.ndarray:
        return np.linalg.inv(self.pose())

    @property
    def ymag(self) -> float:
        return self.half_extent * self.height / max(self.width, self.height)

    @property
    def xmag(self) -> float:
        return self.half_extent * self.width / max(self.width, self.height)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) in LDU -> pixel coordinates (N, 2) as (col, row), and depth (N,).

        Pixel (0, 0) is the top-left corner of the top-left pixel; depth grows away from the eye.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        view = self.view()
        cam = pts @ view[:3, :3].T + view[:3, 3]
        col = (cam[:, 0] / self.xmag + 1.0) * 0.5 * self.width
        row = (1.0 - cam[:, 1] / self.ymag) * 0.5 * self.height
        return np.stack([col, row], axis=1), -cam[:, 2]

    @property
    def ldu_per_pixel(self) -> float:
        return 2.0 * self.xmag / self.width

    def crop(self, top: float, left: float, side: float, size: int) -> Camera:
        """The camera that sees the square of this camera's image whose top-left corner is
        pixel (`left`, `top`) and whose side is `side` pixels, drawn at `size` x `size`
        pixels (the same view, narrowed: `Renderer.render_part` crops)."""
        lpp = self.ldu_per_pixel
        right_ldu = (left + side / 2 - self.width / 2) * lpp
        up_ldu = (self.height / 2 - top - side / 2) * lpp
        pose = self.pose()
        target = np.asarray(self.target, float) + right_ldu * pose[:3, 0] + up_ldu * pose[:3, 1]
        return replace(
            self,
            target=tuple(float(v) for v in target),
            half_extent=side * lpp / 2,
            width=int(size),
            height=int(size),
        )

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Camera:
        d = dict(d)
        d["target"] = tuple(float(v) for v in d["target"])
        return cls(**d)

    @classmethod
    def fit(cls, bbox_min: np.ndarray, bbox_max: np.ndarray, **kw) -> Camera:
        """The camera that frames an axis-aligned box (LDU), centred, with a margin."""
        lo, hi = np.asarray(bbox_min, float), np.asarray(bbox_max, float)
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        return cls.fit_points(corners, **kw)

    @classmethod
    def fit_points(
        cls,
        points: np.ndarray,
        *,
        elevation: float = DEFAULT_ELEVATION,
        azimuth: float = DEFAULT_AZIMUTH,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        margin: float = 1.08,
        min_half_extent: float = 40.0,
    ) -> Camera:
        """The camera whose view is centred on the points' projection and frames it tightly."""
        pts = np.asarray(points, float).reshape(-1, 3)
        lo, hi = pts.min(0), pts.max(0)
        probe = cls(tuple(float(c) for c in (lo + hi) / 2), 1.0, elevation, azimuth, width, height)
        view = probe.view()
        cam = pts @ view[:3, :3].T + view[:3, 3]
        cmin, cmax = cam[:, :2].min(0), cam[:, :2].max(0)
        mid = (cmin + cmax) / 2
        pose = probe.pose()
        target = np.asarray(probe.target) + mid[0] * pose[:3, 0] + mid[1] * pose[:3, 1]
        # half_extent is the half-width along the image's longer side (see xmag / ymag)
        long_side = max(width, height)
        need = (cmax - cmin) / 2 * np.array([long_side / width, long_side / height])
        half = max(float(np.max(need)) * margin, min_half_extent)
        distance = float(np.linalg.norm(hi - lo)) + 2000.0
        return cls(
            tuple(float(c) for c in target), half, elevation, azimuth, width, height, distance
        )
