"""The manual camera: fitting frames the points on any aspect ratio."""

import numpy as np
import pytest

from legoeca.camera import Camera


@pytest.mark.parametrize("size", [(512, 512), (320, 240), (240, 320)])
def test_fit_points_frames_a_tall_column_on_any_aspect(size):
    w, h = size
    pts = np.array([[0, 0, 0], [0, 400, 0], [20, 0, 20], [20, 400, 20], [-60, 0, 40]], float)
    cam = Camera.fit_points(pts, width=w, height=h)
    px, depth = cam.project(pts)
    assert (px >= 0).all() and (px[:, 0] <= w).all() and (px[:, 1] <= h).all()
    assert (depth > 0).all()
    # tight on the limiting side
    span = px.max(0) - px.min(0)
    assert max(span[0] / w, span[1] / h) > 0.85


def test_round_trip_dict():
    cam = Camera.fit(np.zeros(3), np.ones(3) * 100)
    assert Camera.from_dict(cam.to_dict()) == cam
