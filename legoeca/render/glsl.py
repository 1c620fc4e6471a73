"""The renderer's shaders: one pass that writes the item id and the lighting term per pixel.

pyrender's segmentation pass (RenderFlags.SEG) draws each node in one flat colour. These
shaders replace pyrender's segmentation shaders for the `Renderer`'s own context: red and green
carry the id colour (item index + 1, 16 bits), blue carries max(n . l, 0) of the face, with the
face normal taken from screen-space derivatives (exact flat shading, no normals uploaded). The
light is fixed relative to the camera's yaw; the shader derives it from the view matrix.
"""

from __future__ import annotations

from typing import Any

VERTEX = """#version 330 core
layout(location = 0) in vec3 position;
layout(location = INST_M_LOC) in mat4 inst_m;
uniform mat4 P;
uniform mat4 V;
uniform mat4 M;
out vec3 eye_position;

void main()
{
    vec4 eye = V * M * inst_m * vec4(position, 1.0);
    eye_position = eye.xyz;
    gl_Position = P * eye;
}
"""

FRAGMENT = """#version 330 core
uniform vec3 color;
uniform mat4 V;
in vec3 eye_position;
out vec4 frag_color;

void main()
{
    vec3 normal = normalize(cross(dFdx(eye_position), dFdy(eye_position)));
    vec3 up = normalize(V[1].xyz);  // world +y in camera coordinates
    vec3 back = normalize(vec3(0.0, 0.0, 1.0) - up.z * up);  // horizontal, towards the eye
    vec3 right = cross(up, back);
    vec3 light = normalize(LEGO_LIGHT_UP * up + LEGO_LIGHT_RIGHT * right + LEGO_LIGHT_BACK * back);
    frag_color = vec4(color.r, color.g, max(dot(normal, light), 0.0), 1.0);
}
"""


def install(offscreen: Any, light: tuple[float, float, float]) -> Any:
    """Make a pyrender OffscreenRenderer draw its SEG passes with these shaders; return the
    program cache, whose ``light`` may be changed between passes (one program per light).

    `light` is (up, right, back): the light direction's weights on world up and the camera's
    horizontal right and back axes. Only SEG passes work on that renderer afterwards.
    """
    import OpenGL.contextdata
    from pyrender.shader_program import ShaderProgram, ShaderProgramCache

    def light_defines(light: tuple[float, float, float]) -> dict[str, str]:
        up, right, back = light
        return {
            "LEGO_LIGHT_UP": f"{up:.6f}",
            "LEGO_LIGHT_RIGHT": f"{right:.6f}",
            "LEGO_LIGHT_BACK": f"{back:.6f}",
        }

    class Program(ShaderProgram):
        """pyrender's program wrapper, with the source taken from this module."""

        def _load(self, shader_filename: str) -> str:
            text = VERTEX if shader_filename.endswith(".vert") else FRAGMENT
            for name, value in self.defines.items():
                text = text.replace(name, str(value))
            return text

    class Cache(ShaderProgramCache):
        """Program cache that knows only the segmentation shaders, which it replaces."""

        def get_program(
            self,
            vertex_shader: str,
            fragment_shader: str,
            geometry_shader: str | None = None,
            defines: dict | None = None,
        ) -> ShaderProgram:
            if fragment_shader != "segmentation.frag" or geometry_shader is not None:
                raise ValueError(
                    f"this renderer only draws segmentation passes, not {fragment_shader}"
                )
            defines = {**(defines or {}), **light_defines(self.light)}
            key = (OpenGL.contextdata.getContext(), tuple(sorted(defines.items())))
            if key not in self._program_cache:
                self._program_cache[key] = Program(vertex_shader, fragment_shader, None, defines)
            return self._program_cache[key]

    cache = Cache()
    cache.light = light
    offscreen._renderer._program_cache = cache
    return cache
