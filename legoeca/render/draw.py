"""The renderer's draw pass: pyrender's segmentation pass with its per-node overhead removed.

pyrender's forward pass sets five uniforms per node by name (a `glGetUniformLocation` and a
checked PyOpenGL call each), sorts and poses every node of the scene (drawn or not) and resets
the same GL state before every draw. With one node per part that costs about 0.3 ms per part,
which is most of a manual-sized frame on a CPU renderer (docs/reference/shards.md, "The draw pass").

`install` replaces that pass, for SEG passes only, with one that issues the same GL calls
that change anything, in the same order and with the same values: the same nodes drawn in
pyrender's far-to-near order, the same program, the same matrices and id colours rounded to
float32 as PyOpenGL rounds them, the same fixed state. The frames are byte-identical to
pyrender's (tests/test_render_draw.py) but for one thing: nodes at the same distance are drawn
in the order of the items asked for, where pyrender takes the order of its scene's node set,
which follows the nodes' memory addresses. Where two such parts meet at the same depth (an
assembler's answer may put parts on top of each other) the first one drawn shows, so
pyrender's frame could change with what the process did before: two benchmark runs of one seed
differed on one step that way (docs/notes/2026-12-speed-4.md).
"""

from __future__ import annotations

import ctypes
from types import MethodType
from typing import Any

import numpy as np


def install(offscreen: Any) -> None:
    """Make this pyrender OffscreenRenderer draw its SEG passes with `seg_pass`."""
    inner = offscreen._renderer
    inner._pyrender_forward_pass = inner._forward_pass
    inner._forward_pass = MethodType(seg_pass, inner)


def draw_order(scene: Any, seg_node_map: dict) -> list[tuple[Any, np.ndarray]]:
    """(node, pose) of the nodes of `seg_node_map` in pyrender's drawing order: solid before
    transparent, each group far to near from the camera; ties in `seg_node_map`'s order (the
    items' order), never in the scene's node set's, so a frame is a function of its items."""
    cam = scene.get_pose(scene.main_camera_node)[:3, 3]
    solid, clear = [], []
    for node in seg_node_map:
        if node.mesh.is_visible:
            pose = scene.get_pose(node)
            far = -np.linalg.norm(pose[:3, 3] - cam)
            (clear if node.mesh.is_transparent else solid).append((far, node, pose))
    for group in (solid, clear):
        group.sort(key=lambda entry: entry[0])  # stable, as pyrender's sort
    return [(node, pose) for _, node, pose in solid + clear]


def seg_pass(self: Any, scene: Any, flags: int, seg_node_map: dict | None = None) -> Any:
    """pyrender `Renderer._forward_pass` for SEG flags, without the per-node overhead; any
    other pass goes to pyrender's own."""
    from OpenGL import GL
    from pyrender.constants import GLTF, ProgramFlags, RenderFlags

    if not flags & RenderFlags.SEG:
        return self._pyrender_forward_pass(scene, flags, seg_node_map=seg_node_map)
    seg_node_map = seg_node_map or {}
    self._configure_forward_pass_viewport(flags)
    GL.glClearColor(0.0, 0.0, 0.0, 1.0)
    GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
    GL.glDisable(GL.GL_MULTISAMPLE)
    # the state pyrender sets before every SEG draw, set once: no draw changes it
    GL.glEnable(GL.GL_CULL_FACE)
    GL.glEnable(GL.GL_BLEND)
    GL.glCullFace(GL.GL_BACK)
    GL.glBlendFunc(GL.GL_ONE, GL.GL_ZERO)
    GL.glPolygonMode(GL.GL_FRONT_AND_BACK, GL.GL_FILL)
    GL.glDisable(GL.GL_PROGRAM_POINT_SIZE)
    V, P = self._get_camera_matrices(scene)
    programs: dict[int, Any] = {}  # the program of each kind of primitive, this frame
    bound = None  # (program, location of M, location of color)
    for node, pose in draw_order(scene, seg_node_map):
        r, g, b = _float32(np.asanyarray(seg_node_map[node]) / 255.0).tolist()
        model = _float32(pose)
        for primitive in node.mesh.primitives:
            if primitive.mode == GLTF.POINTS:
                raise ValueError("the renderer draws triangles only")
            program = programs.get(primitive.buf_flags)
            if program is None:
                program = programs[primitive.buf_flags] = self._get_primitive_program(
                    primitive, flags, ProgramFlags.USE_MATERIAL
                )
            if bound is None or bound[0] is not program:
                bound = _bind(program, V, P)
            GL.glUniform3f(bound[2], r, g, b)  # float32 values: passed exactly
            GL.glUniformMatrix4fv(bound[1], 1, GL.GL_TRUE, model)
            GL.glBindVertexArray(primitive._vaid)
            instances = 1 if primitive.poses is None else len(primitive.poses)
            if primitive.indices is not None:
                GL.glDrawElementsInstanced(
                    primitive.mode,
                    primitive.indices.size,
                    GL.GL_UNSIGNED_INT,
                    ctypes.c_void_p(0),
                    instances,
                )
            else:
                GL.glDrawArraysInstanced(primitive.mode, 0, len(primitive.positions), instances)
    GL.glBindVertexArray(0)
    if bound is not None:
        GL.glUseProgram(0)
    GL.glFlush()
    if flags & RenderFlags.OFFSCREEN:
        return self._read_main_framebuffer(scene, flags)
    return None


def _bind(program: Any, V: np.ndarray, P: np.ndarray) -> tuple[Any, int, int]:
    """Use `program` with the frame's camera matrices; its (program, M, color) locations."""
    from OpenGL import GL

    program._bind()
    for name, value in (("V", V), ("P", P)):
        GL.glUniformMatrix4fv(_location(program, name), 1, GL.GL_TRUE, _float32(value))
    return program, _location(program, "M"), _location(program, "color")


def _location(program: Any, name: str) -> int:
    """A uniform's location in `program` (looked up once per program)."""
    from OpenGL import GL

    cache = program.__dict__.setdefault("_legoeca_locations", {})
    if name not in cache:
        loc = GL.glGetUniformLocation(program._program_id, name)
        if loc == -1:
            raise ValueError(f"the shader has no uniform {name!r}")
        cache[name] = loc
    return cache[name]


def _float32(value: np.ndarray) -> np.ndarray:
    """`value` as the contiguous float32 array PyOpenGL would have made of it."""
    return np.ascontiguousarray(value, dtype=np.float32)
