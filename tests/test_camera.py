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


@pytest.mark.parametrize("square", [(100.0, 40.0, 64.0), (-10.0, 300.0, 250.0), (7.0, 7.0, 3.0)])
def test_crop_sees_the_square_of_the_image(square):
    cam = Camera.fit(np.zeros(3), np.array([80.0, 48.0, 60.0]))
    top, left, side = square
    size = 128
    sub = cam.crop(top, left, side, size)
    assert (sub.width, sub.height, sub.elevation, sub.azimuth) == (128, 128, 30.0, 225.0)
    pts = np.random.default_rng(0).uniform(-50, 100, (20, 3))
    (px, depth), (sub_px, sub_depth) = cam.project(pts), sub.project(pts)
    expected = (px - np.array([left, top])) * size / side
    np.testing.assert_allclose(sub_px, expected, atol=1e-6)
    np.testing.assert_allclose(sub_depth, depth, atol=1e-6)  # the same view, narrowed
