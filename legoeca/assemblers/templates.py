"""What a part looks like from the manual camera: surface samples that cover its silhouette.

A template is the part drawn alone by the manual renderer and back-projected: points on its
visible surface (LDU, relative to the pose origin) with the brightness the shading gives
them, and points on its drawn lines, so that comparing the image at the projected points
measures how well a placement explains the picture. The camera is orthographic, so
projecting a translated template is adding one 2-D offset: `Projection` holds that map.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..assembly import Placement, Pose
from ..camera import Camera
from ..colors import rgb
from ..parts import Part
from ..parts.geometry import HALF, PLATE_HEIGHT

SPACING_LDU = 3.0  # grid step of the surface samples in the image plane
WHITE = 15  # LDraw colour the templates are drawn in
LINE_BELOW = 0.4  # brightness under which a template pixel is a drawn line (shading >= 0.5)
HALF_UNITS_LDU = np.array([HALF, PLATE_HEIGHT, HALF])  # (half stud, plate, half stud) in LDU
WHITE_RGB = float(np.mean(rgb(WHITE)))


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
    """What one part at one yaw shows from the camera direction (LDU, relative to the pose).

    `points` lie on its visible surface on a regular grid of the image plane (anchored at the
    pose origin, so yaws that share a body share its samples), with `shade` the brightness
    the manual gives each (0..1, the part drawn in white).
    """

    part_id: str
    yaw: int
    points: np.ndarray  # (N, 3)
    shade: np.ndarray  # (N,) float32


def render_template(part: Part, yaw: int, camera: Camera, renderer) -> Template:
    """Draw the part alone, in white, at the origin with `yaw`, seen from the camera's
    direction at about 1 LDU per pixel, and back-project a grid of its pixels to 3-D."""
    from ..scene import scene_items

    w, h = renderer.width, renderer.height
    radius = float(np.linalg.norm(np.abs(part.mesh.bounds).max(axis=0))) * 1.05 + 2.0
    ldu_px = max(1.0, 2.0 * radius / min(w, h))
    cam = replace(
        camera,
        target=(0.0, 0.0, 0.0),
        half_extent=ldu_px * max(w, h) / 2.0,
        width=w,
        height=h,
        distance=radius + 1000.0,
    )
    res = renderer.render(
        scene_items([Placement(part.id, Pose(0, 0, 0, yaw), WHITE)]),
        cam,
        color=True,
        masks=True,
        depth=True,
    )
    fg = res.masks >= 0
    value = res.color.astype(np.float32).mean(axis=2) / 255.0 / WHITE_RGB
    line = fg & (value < LINE_BELOW)
    rows, cols = np.mgrid[0:h, 0:w]
    dr, dc = rows - h // 2, cols - w // 2
    stride = max(1, int(round(SPACING_LDU / ldu_px)))
    grid = (dr % stride == 0) & (dc % stride == 0)
    surf = fg & ~line & grid
    return Template(
        part.id,
        yaw,
        _back_project(cam, res.depth, surf),
        np.clip(value[surf], 0.0, 1.0),
    )


def _back_project(cam: Camera, depth: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """World points (LDU) of the selected pixels' surfaces, from the eye distance."""
    rows, cols = np.nonzero(sel)
    x = ((cols + 0.5) / cam.width * 2.0 - 1.0) * cam.xmag
    y = (1.0 - (rows + 0.5) / cam.height * 2.0) * cam.ymag
    pose = cam.pose()
    right, up, back, eye = pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3]
    d = depth[rows, cols].astype(float)
    return eye + np.outer(x, right) + np.outer(y, up) - np.outer(d, back)
