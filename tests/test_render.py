"""Offscreen renderer: images, exact masks, agreement with Camera.project, backend choice."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import trimesh

from legoeca.camera import Camera
from legoeca.render import Renderer, RenderItem
from legoeca.render.backend import Probe

RED, GREEN, BLUE, GREY = (0.8, 0.1, 0.1), (0.1, 0.7, 0.2), (0.1, 0.2, 0.8), (0.6, 0.6, 0.6)


def brick(size: tuple[float, float, float] = (40.0, 24.0, 20.0)) -> trimesh.Trimesh:
    """A box in LDU with its origin at the bottom centre (LDraw part convention)."""
    mesh = trimesh.creation.box(size)
    mesh.apply_translation((0.0, size[1] / 2, 0.0))
    return mesh


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """4x4 LDU transform: yaw (degrees) about +y, then translation."""
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    m = np.eye(4)
    m[:3, :3] = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    m[:3, 3] = (x, y, z)
    return m


def fit(items: list[RenderItem], width: int = 512, height: int = 512) -> Camera:
    """Camera framing the items' world bounding box."""
    pts = np.concatenate([trimesh.transform_points(it.mesh.vertices, it.transform) for it in items])
    return Camera.fit(pts.min(axis=0), pts.max(axis=0), width=width, height=height)


def corners(item: RenderItem) -> np.ndarray:
    """World coordinates of the 8 corners of a box item."""
    return trimesh.transform_points(trimesh.bounds.corners(item.mesh.bounds), item.transform)


@pytest.fixture(scope="module")
def renderer():
    with Renderer(512, 512) as r:
        yield r


@pytest.fixture(scope="module")
def scene() -> tuple[list[RenderItem], Camera]:
    mesh = brick()
    items = [
        RenderItem(mesh, pose(0, 0, 0), RED),
        RenderItem(mesh, pose(60, 0, 0, yaw=90), GREEN),
        RenderItem(brick((20, 8, 20)), pose(-50, 0, 40), BLUE),
    ]
    return items, fit(items)


def test_image_not_blank_and_every_item_in_its_mask(renderer, scene):
    items, cam = scene
    res = renderer.render(items, cam)
    assert res.color.shape == (512, 512, 3) and res.color.dtype == np.uint8
    assert res.masks.dtype == np.int16 and res.depth.dtype == np.float32
    assert (res.color < 250).any(axis=2).mean() > 0.02
    assert (res.color[res.masks < 0] == 255).all()  # white background
    assert (res.depth[res.masks < 0] == 0).all() and (res.depth[res.masks >= 0] > 0).all()
    for i, item in enumerate(items):
        region = res.color[res.masks == i].astype(float)
        assert len(region) > 200
        assert np.argmax(region.mean(axis=0)) == int(np.argmax(item.color))


def test_masks_exact_under_occlusion(renderer):
    mesh = brick()
    items = [  # three boxes overlapping on screen at different depths
        RenderItem(mesh, pose(0, 0, 0), RED),
        RenderItem(mesh, pose(-25, 10, -15), GREEN),
        RenderItem(mesh, pose(15, 20, 10, yaw=90), BLUE),
    ]
    cam = fit(items)
    res = renderer.render(items, cam)
    alone = np.stack([renderer.render_part(it, cam, color=False, depth=True).depth for it in items])
    alone[alone == 0] = 1e9  # not covered
    nearest = np.argmin(alone, axis=0)
    ranked = np.sort(alone, axis=0)
    covered = ranked[0] < 1e9
    clear = covered & (ranked[1] - ranked[0] > 1e-2)  # skip exact ties (touching faces)
    np.testing.assert_array_equal(res.masks >= 0, covered)
    np.testing.assert_array_equal(res.masks[clear], nearest[clear])
    assert len(np.unique(nearest[clear])) == 3  # every box is partly visible and partly hidden
    np.testing.assert_allclose(res.depth[covered], ranked[0][covered], atol=1e-2)


@pytest.mark.parametrize("size", [(512, 512), (320, 240)])
def test_camera_project_agrees_with_silhouette(renderer, size):
    item = RenderItem(brick(), pose(30, 8, -20, yaw=90), GREY)
    cam = fit([item], *size)
    r = renderer if size == (512, 512) else Renderer(*size)
    res = r.render([item], cam, color=False)
    uv, depth = cam.project(corners(item))
    rows, cols = np.nonzero(res.masks == 0)
    # Pixel (c, r) is drawn when its centre (c + 0.5, r + 0.5) is inside the silhouette.
    assert abs(cols.min() + 0.5 - uv[:, 0].min()) <= 1.0
    assert abs(cols.max() + 0.5 - uv[:, 0].max()) <= 1.0
    assert abs(rows.min() + 0.5 - uv[:, 1].min()) <= 1.0
    assert abs(rows.max() + 0.5 - uv[:, 1].max()) <= 1.0
    for k in (np.argmin(uv[:, 0]), np.argmax(uv[:, 0]), np.argmin(uv[:, 1]), np.argmax(uv[:, 1])):
        # the silhouette's extreme corner lies within ~1 px of the projected corner
        d = np.hypot(cols + 0.5 - uv[k, 0], rows + 0.5 - uv[k, 1])
        assert d.min() <= 1.5
    # Depth: the visible top face's centre, where Camera.project says.
    top = trimesh.transform_points([[0.0, 24.0, 0.0]], item.transform)
    (c, rr), d = cam.project(top)[0][0], cam.project(top)[1][0]
    assert abs(res.depth[int(rr), int(c)] - d) < 0.05
    assert abs(depth.min() - res.depth[res.depth > 0].min()) < 1.0
    if r is not renderer:
        r.close()


def test_deterministic(renderer, scene):
    items, cam = scene
    first = renderer.render(items, cam)
    renderer.render(items[:1], cam)  # other work in between must not leak into the next frame
    second = renderer.render(items, cam)
    for name in ("color", "depth", "masks"):
        assert getattr(first, name).tobytes() == getattr(second, name).tobytes(), name


def test_reuse_answers_a_remembered_scene_with_the_same_bytes(renderer, scene, monkeypatch):
    """`reuse=True` draws a scene once and answers the same items and camera again with
    copies of that frame; any change of mesh, pose, colour, order or camera draws anew."""
    from legoeca.render.renderer import REMEMBERED

    items, cam = scene
    fresh = renderer.render(items, cam)
    drawn = []
    draw = renderer._draw
    monkeypatch.setattr(renderer, "_draw", lambda *a: drawn.append(len(a[0])) or draw(*a))
    first = renderer.render(items, cam, reuse=True)
    assert drawn == [3]
    first.color[:] = 0  # the caller's arrays are its own
    again = renderer.render(items, cam, color=True, masks=False, depth=True, reuse=True)
    assert drawn == [3] and again.masks is None
    assert again.color.tobytes() == fresh.color.tobytes()
    assert again.depth.tobytes() == fresh.depth.tobytes()
    moved = [items[0], RenderItem(items[1].mesh, pose(61, 0, 0, yaw=90), GREEN), items[2]]
    recoloured = [items[0], RenderItem(items[1].mesh, items[1].transform, BLUE), items[2]]
    other_mesh = [items[0], RenderItem(brick(), items[1].transform, GREEN), items[2]]
    for variant in (moved, recoloured, other_mesh, items[::-1], items[:2]):
        renderer.render(variant, cam, reuse=True)
    renderer.render(items, cam)
    assert drawn == [3, 3, 3, 3, 3, 2, 3]  # the plain render never looks at what is kept
    assert len(renderer._remembered) == REMEMBERED  # only the last few are kept
    renderer.render(items, cam, reuse=True)  # pushed out by the five variants: drawn again
    assert drawn[-1] == 3 and len(drawn) == 8
    assert renderer.render(items, cam, reuse=True).masks.tobytes() == fresh.masks.tobytes()
    assert len(drawn) == 8


def test_box_faces_are_shaded_apart(renderer):
    item = RenderItem(brick((40, 40, 40)), pose(), GREY)
    cam = fit([item])
    img = renderer.render([item], cam).color.astype(float).sum(axis=2)
    # The camera (azimuth 225) sees the top and the -x and -z faces: sample their centres.
    centres = np.array([[0.0, 40.0, 0.0], [-20.0, 20.0, 0.0], [0.0, 20.0, -20.0]])
    top, left, right = (img[int(r), int(c)] for c, r in cam.project(centres)[0])
    assert top > left and top > right and abs(left - right) > 10


def test_render_part_crop(renderer, scene):
    items, cam = scene
    part = renderer.render_part(items[2], cam, crop=64, masks=True, depth=True)
    assert part.color.shape == (64, 64, 3) and part.masks.shape == (64, 64)
    assert part.depth.shape == (64, 64)
    rows, cols = np.nonzero(part.masks == 0)
    assert max(np.ptp(rows), np.ptp(cols)) >= 0.75 * 64  # tight around the part
    assert (part.masks >= 0).sum() > 0.3 * 64 * 64
    full = renderer.render_part(items[2], cam)
    assert full.color.shape == (512, 512, 3) and full.masks is None and full.depth is None


def test_crop_draws_the_part_where_the_frame_shows_it(renderer, scene):
    """A crop is drawn directly in its square (Camera.crop), at 1x when the square is at most
    the crop and at 2x then resized when it is wider: its mask is the full frame's mask, cut
    to the square and sampled, but for pixels on the part's outline."""
    items, cam = scene
    for crop in (32, 256):  # the squares here are wider than 32 and narrower than 256
        for item in items:
            top, left, side = renderer.crop_square(item, cam)
            assert 32 < side < 256
            part = renderer.render_part(item, cam, crop=crop, masks=True, depth=True)
            full = renderer.render([item], cam, color=False, masks=True, depth=False).masks
            idx = np.floor((np.arange(crop) + 0.5) * side / crop).astype(int)
            cut = full[top + idx][:, left + idx] >= 0
            drawn = part.masks >= 0
            assert (drawn & cut).sum() / (drawn | cut).sum() > 0.9
            assert (part.depth[drawn] > 0).all() and (part.depth[~drawn] == 0).all()
            if crop > side:  # drawn at its own size: white exactly off the part
                assert (part.color[~drawn] == 255).all()
            assert (part.color[~drawn] == 255).all(axis=1).mean() > 0.75  # but the outline


def test_crops_are_the_same_bytes_from_any_renderer(renderer, scene):
    items, cam = scene
    first = [renderer.render_part(it, cam, crop=64).color for it in items]
    renderer.render(items, cam)  # other frames in between change nothing
    with Renderer(512, 512) as fresh:
        for it, want in zip(reversed(items), reversed(first), strict=True):
            np.testing.assert_array_equal(fresh.render_part(it, cam, crop=64).color, want)
            np.testing.assert_array_equal(renderer.render_part(it, cam, crop=64).color, want)


def test_crop_of_a_part_out_of_view_is_the_whole_frame(renderer, scene):
    items, cam = scene
    away = RenderItem(items[0].mesh, pose(5000, 0, 0), RED)
    assert renderer.crop_square(away, cam) == (0, 0, 512)
    part = renderer.render_part(away, cam, crop=64, masks=True)
    assert (part.color == 255).all() and (part.masks == -1).all()


def test_only_requested_outputs(renderer, scene):
    items, cam = scene
    res = renderer.render(items, cam, color=False, masks=True, depth=False)
    assert res.color is None and res.depth is None and res.masks is not None
    depth_only = renderer.render(items, cam, color=False, masks=False, depth=True)
    assert depth_only.color is None and depth_only.masks is None
    np.testing.assert_array_equal(depth_only.depth, renderer.render(items, cam).depth)
    with pytest.raises(ValueError):
        renderer.render(items, fit(items, 256, 256))


def test_meshes_uploaded_once_and_released(renderer):
    mesh = brick((20, 24, 20))
    items = [RenderItem(mesh, pose(40 * k, 0, 0), RED) for k in range(4)]
    cam = fit(items)
    gc.collect()
    renderer.render([], cam)  # drops meshes that earlier tests let die
    before = len(renderer._uploaded)
    renderer.render(items, cam)
    renderer.render(items[:2], cam)
    entry = renderer._uploaded[id(mesh)]
    assert len(renderer._uploaded) == before + 1 and len(entry.nodes) == 4
    del items, mesh, entry
    gc.collect()
    renderer.render([], cam)
    assert len(renderer._uploaded) == before


def test_renders_in_loky_workers(renderer):
    from joblib import Parallel, delayed

    def job(k: int) -> tuple[str, int]:
        # Fresh interpreter: the backend comes from PYOPENGL_PLATFORM, inherited from us.
        from legoeca.render import Renderer as WorkerRenderer

        item = RenderItem(brick(), pose(yaw=90 * k), RED)
        with WorkerRenderer(64, 64) as r:
            return r.backend, int((r.render([item], fit([item], 64, 64)).masks == 0).sum())

    results = Parallel(n_jobs=2, backend="loky")(delayed(job)(k) for k in range(2))
    assert [b for b, _ in results] == [renderer.backend] * 2
    assert all(n > 500 for _, n in results)


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    """Run Python code in a fresh interpreter with extra environment variables."""
    full_env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"} | env
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        env=full_env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_backend_selection_honours_env():
    code = """
        import os, sys
        from legoeca.render.backend import select_backend
        out = []
        for name in ("osmesa", "egl"):
            os.environ["PYOPENGL_PLATFORM"] = name
            out.append(select_backend(None))
        out.append(select_backend("osmesa"))  # an explicit choice beats the environment
        out.append(os.environ["PYOPENGL_PLATFORM"])
        os.environ["PYOPENGL_PLATFORM"] = "bogus"
        try:
            select_backend(None)
        except ValueError:
            out.append("rejected")
        out.append(str("OpenGL" in sys.modules))  # nothing was bound (no probing needed)
        print(*out)
    """
    proc = _run(code)
    assert proc.stdout.split() == ["osmesa", "egl", "osmesa", "osmesa", "rejected", "False"], (
        proc.stderr
    )


def test_osmesa_context_lookup_is_stable(renderer, scene):
    """The fix: one shader program however many frames; PyOpenGL's context stores stop growing."""
    code = """
        import numpy as np, trimesh
        from legoeca.camera import Camera
        from legoeca.render import Renderer, RenderItem
        r = Renderer(64, 64, backend="osmesa")
        item = RenderItem(trimesh.creation.box((40, 24, 20)), np.eye(4), (0.5, 0.5, 0.5))
        cam = Camera.fit(np.array([-20, -12, -10]), np.array([20, 12, 10]), width=64, height=64)
        r.render([item], cam)
        import OpenGL.contextdata as cd, OpenGL.platform as p
        stores = len(cd.storedPointers)
        for _ in range(5):
            r.render([item], cam)
        print(len(r._offscreen._renderer._program_cache._program_cache),
              len(cd.storedPointers) - stores, type(p.GetCurrentContext()).__name__)
    """
    if renderer.backend == "osmesa":  # check this process's renderer; no subprocess needed
        import OpenGL.contextdata
        import OpenGL.platform

        renderer.render(*scene)
        stores = len(OpenGL.contextdata.storedPointers)
        for _ in range(3):
            renderer.render(*scene)
        programs = renderer._offscreen._renderer._program_cache._program_cache
        out = [len(programs), len(OpenGL.contextdata.storedPointers) - stores]
        out = [*map(str, out), type(OpenGL.platform.GetCurrentContext()).__name__]
    else:
        proc = _run(code)
        if "OSMesa" in proc.stderr and proc.returncode != 0:
            reason = proc.stderr.strip().splitlines()[-1]
            pytest.skip(f"OSMesa not available ({reason}): make system-deps installs Mesa")
        out = proc.stdout.split()
    assert out == ["1", "0", "int"]


def test_doctor_report(monkeypatch):
    from legoeca import doctor

    fake = {
        "egl": Probe("egl", True, "llvmpipe (LLVM 15) | 4.5 Mesa"),
        "osmesa": Probe("osmesa", False, "libOSMesa not found"),
    }
    monkeypatch.setattr(doctor, "probe_backends", lambda names: fake)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    rows = dict(doctor.doctor_report())
    assert rows["numpy"] == np.__version__ and rows["python"].startswith(sys.version.split()[0])
    assert (
        rows["backend egl"].startswith("ok")
        and "apt-get install libosmesa6" in rows["backend osmesa"]
    )
    assert rows["backend used"].startswith("egl")
    text = doctor.format_doctor(list(rows.items()))
    assert "torch" in text and len(text.splitlines()) == len(rows)
