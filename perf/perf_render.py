"""Renderer speed: ms per 512x512 frame (colour + masks) for a 30-part scene, ours vs bare pyrender.

Each backend runs in its own process (PyOpenGL binds one platform per process). Measured:
  ours      Renderer.render(color=True, masks=True, depth=False)
  bare-seg  pyrender OffscreenRenderer.render on the very scene and renderer ours uses (its one
            GL pass, with our shaders); ours minus this is our whole overhead
  bare-lit  the usual pyrender set-up: Mesh.from_trimesh + directional light, one lit pass
            (colour only: masks would need a second pass)
  unfixed   bare-lit on OSMesa without the context fix in legoeca.render.fixes
The last line is ours / bare-seg on the default backend (target <= 1.2).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
import trimesh

WIDTH = HEIGHT = 512
N_PARTS = 30


def _stud() -> trimesh.Trimesh:
    """A LEGO stud (12 LDU across, 4 high) standing on y = 0."""
    stud = trimesh.creation.cylinder(radius=6.0, height=4.0, sections=48)
    stud.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0)))
    stud.apply_translation((0.0, 2.0, 0.0))
    return stud


def _brick(length: int, width: int, height: float) -> trimesh.Trimesh:
    """A box of length x width studs, `height` LDU high, origin at the bottom centre, studded."""
    body = trimesh.creation.box((20.0 * length, height, 20.0 * width))
    body.apply_translation((0.0, height / 2, 0.0))
    studs = []
    for i in range(length):
        for j in range(width):
            s = _stud()
            s.apply_translation(
                (20.0 * (i - (length - 1) / 2), height, 20.0 * (j - (width - 1) / 2))
            )
            studs.append(s)
    return trimesh.util.concatenate([body, *studs])


def scene_items() -> tuple[list, object]:
    """30 studded parts (~1.5k triangles each, 3 shared meshes) on a lattice, and their camera."""
    from legoeca.camera import Camera
    from legoeca.render import RenderItem

    meshes = [_brick(4, 2, 24.0), _brick(2, 4, 8.0), _brick(8, 1, 24.0)]
    rng = np.random.default_rng(0)
    items = []
    for k in range(N_PARTS):
        pose = np.eye(4)
        pose[:3, 3] = (80.0 * (k % 5) - 160.0, 24.0 * (k // 10), 80.0 * ((k // 5) % 2) - 40.0)
        pose[:3, 3] += (0.0, 0.0, 20.0 * (k // 10))
        items.append(RenderItem(meshes[k % 3], pose, tuple(rng.uniform(0.1, 0.9, 3))))
    pts = np.concatenate([it.mesh.bounds + it.transform[:3, 3] for it in items])
    return items, Camera.fit(pts.min(axis=0), pts.max(axis=0), width=WIDTH, height=HEIGHT)


def _time(fns: dict, frames: int, warmup: int = 2) -> dict[str, float]:
    """Median ms per call of each function, calls interleaved so machine load hits all alike."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(frames):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    return {name: 1000.0 * float(np.median(ts)) for name, ts in times.items()}


def _lit_scene(pyrender, items, camera):
    """The textbook pyrender scene for the same parts: from_trimesh meshes, one light."""
    scene = pyrender.Scene(bg_color=(1.0, 1.0, 1.0, 1.0), ambient_light=(0.4, 0.4, 0.4))
    cache = {}
    for it in items:
        if id(it.mesh) not in cache:
            cache[id(it.mesh)] = pyrender.Mesh.from_trimesh(it.mesh, smooth=False)
        scene.add(cache[id(it.mesh)], pose=it.transform)
    cam = pyrender.OrthographicCamera(
        xmag=camera.xmag,
        ymag=camera.ymag,
        znear=camera.distance - 1500,
        zfar=camera.distance + 1500,
    )
    scene.add(cam, pose=camera.pose())
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=camera.pose())
    return scene


def worker(mode: str, backend: str, frames: int) -> dict[str, float]:
    """Run the measurements of one process; `mode` is 'fixed' or 'unfixed'."""
    items, camera = scene_items()
    out: dict[str, float] = {}
    if mode == "unfixed":  # what pyrender alone does on numpy 2 + PyOpenGL 3.1.10 + OSMesa
        os.environ["PYOPENGL_PLATFORM"] = backend
        np.infty = np.inf  # the numpy part of the fix only, or pyrender cannot run at all
        import pyrender

        r = pyrender.OffscreenRenderer(WIDTH, HEIGHT)
        scene = _lit_scene(pyrender, items, camera)
        out.update(_time({"unfixed": lambda: r.render(scene)}, frames))
        out["programs"] = len(r._renderer._program_cache._program_cache)
        return out

    from legoeca.render import Renderer

    with Renderer(WIDTH, HEIGHT, backend=backend) as ours:
        pyrender = ours._pr
        ours.render(items, camera)
        seg_map, _, _ = ours._stage(items, camera)  # the exact scene and pass ours renders
        flags = pyrender.RenderFlags.SEG
        lit = pyrender.OffscreenRenderer(WIDTH, HEIGHT)  # its own context: ours stays untouched
        scene = _lit_scene(pyrender, items, camera)
        fns = {
            "ours": lambda: ours.render(items, camera, depth=False),
            "bare-seg": lambda: ours._offscreen.render(ours._scene, flags, seg_map),
            "bare-lit": lambda: lit.render(scene),
        }
        out.update(_time(fns, frames))
        out["programs"] = len(lit._renderer._program_cache._program_cache)
        lit.delete()
    return out


def _spawn(mode: str, backend: str, frames: int) -> dict[str, float] | str:
    """Run `worker` in a fresh interpreter; its JSON result, or the error text."""
    cmd = [sys.executable, __file__, "--worker", mode, backend, "--frames", str(frames)]
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    if proc.returncode != 0:
        return (proc.stderr.strip().splitlines() or ["failed"])[-1]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    """Measure every backend that works, then print the ratio for the default one."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", nargs=2, metavar=("MODE", "BACKEND"))
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.worker[0], args.worker[1], args.frames)))
        return

    from legoeca.render.backend import SUPPORTED, available_backends, select_backend

    default = os.environ.get("PYOPENGL_PLATFORM") or select_backend(None)
    works = available_backends()
    tris = sum(len(it.mesh.faces) for it in scene_items()[0])
    print(f"scene: {N_PARTS} parts, {tris} triangles, {WIDTH}x{HEIGHT}; ms/frame (median)")
    results = {}
    for backend in SUPPORTED:
        if works[backend] is not None:
            print(f"{backend:7s} unavailable: {works[backend]}")
            continue
        res = _spawn("fixed", backend, args.frames)
        results[backend] = res
        if isinstance(res, str):
            print(f"{backend:7s} failed: {res}")
            continue
        print(
            f"{backend:7s} ours {res['ours']:7.1f}  bare-seg {res['bare-seg']:7.1f}  "
            f"bare-lit {res['bare-lit']:7.1f}  (shader programs cached: {res['programs']:.0f})"
        )
        if backend == "osmesa":
            old = _spawn("unfixed", backend, max(3, args.frames // 4))
            if isinstance(old, str):
                print(f"osmesa  without the context fix failed: {old}")
            else:
                print(
                    f"osmesa  bare-lit without the context fix {old['unfixed']:7.1f} "
                    f"(shader programs cached: {old['programs']:.0f}) vs {res['bare-lit']:.1f} with"
                )
    res = results.get(default)
    if not isinstance(res, dict):
        sys.exit(f"default backend {default} could not be measured")
    print(f"default backend {default}: ours/bare-lit {res['ours'] / res['bare-lit']:.2f}")
    print(f"ratio ours/bare-seg ({default}): {res['ours'] / res['bare-seg']:.2f}")


if __name__ == "__main__":
    main()
