"""Choose PyOpenGL's offscreen platform (EGL or OSMesa) before OpenGL is imported.

PyOpenGL binds its platform once per process, at `import OpenGL.platform`, from the
`PYOPENGL_PLATFORM` environment variable; pyrender reads the same variable when it opens a
context. So the choice is made here, written to the environment (where joblib/loky workers
inherit it), and never changed afterwards in the same process. Call `select_backend()` in a
parent process before starting workers, so that they skip the probing (about a second).
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from dataclasses import dataclass

ENV_VAR = "PYOPENGL_PLATFORM"
SUPPORTED = ("egl", "osmesa")
# Renderer strings of software rasterisers: there OSMesa is preferred over EGL, because
# pyrender's EGL path renders into 4x multisampled framebuffers and blits them, which costs
# 1.3-2x more CPU time on llvmpipe than OSMesa's single-sampled buffer.
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "swiftshader", "lavapipe")
INSTALL_HINTS = {
    "egl": "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri",
    "osmesa": "apt-get install libosmesa6",
}
_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}
_PROBE_TIMEOUT_S = 60.0

# Runs in a fresh interpreter with PYOPENGL_PLATFORM set: open a tiny pyrender context, draw an
# empty scene, print the GL renderer string.
_PROBE_CODE = """
import numpy as np
if not hasattr(np, "infty"):
    np.infty = np.inf
import pyrender
from OpenGL import GL
r = pyrender.OffscreenRenderer(8, 8)
s = pyrender.Scene()
s.add(pyrender.OrthographicCamera(xmag=1.0, ymag=1.0))
r.render(s)
print(GL.glGetString(GL.GL_RENDERER).decode(), "|", GL.glGetString(GL.GL_VERSION).decode())
r.delete()
"""


@dataclass(frozen=True)
class Probe:
    """Outcome of trying one backend: `ok`, and the GL renderer string or the failure reason."""

    name: str
    ok: bool
    detail: str

    @property
    def hint(self) -> str | None:
        """None when the backend works, else a one-line fix suggestion with the reason."""
        if self.ok:
            return None
        return f"{INSTALL_HINTS.get(self.name, 'unsupported backend')} ({self.detail})"


def active_backend() -> str | None:
    """The platform OpenGL is already bound to in this process, or None if not imported yet."""
    platform = sys.modules.get("OpenGL.platform")
    current = getattr(platform, "PLATFORM", None)
    if current is None:
        return None
    return type(current).__module__.rsplit(".", 1)[-1]


def probe_backends(names: tuple[str, ...] = SUPPORTED) -> dict[str, Probe]:
    """Try to open a context with each backend, in parallel subprocesses (a crash cannot hurt
    this process, and a backend's libraries never get loaded here)."""
    results: dict[str, Probe] = {}
    running: dict[str, subprocess.Popen] = {}
    for name in names:
        if name not in SUPPORTED:
            results[name] = Probe(name, False, f"not one of {', '.join(SUPPORTED)}")
        elif ctypes.util.find_library(_LIBRARIES[name]) is None:
            results[name] = Probe(name, False, f"lib{_LIBRARIES[name]} not found")
        else:
            running[name] = subprocess.Popen(
                [sys.executable, "-c", _PROBE_CODE],
                env={**os.environ, ENV_VAR: name},
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
    for name, proc in running.items():
        results[name] = _finish(name, proc)
    return {name: results[name] for name in names}


def _finish(name: str, proc: subprocess.Popen) -> Probe:
    """Wait for one probe subprocess and turn its output into a Probe."""
    try:
        out, err = proc.communicate(timeout=_PROBE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return Probe(name, False, f"context creation hung for {_PROBE_TIMEOUT_S:.0f} s")
    if proc.returncode == 0:
        lines = out.strip().splitlines()
        return Probe(name, True, lines[-1] if lines else "")
    lines = [ln.strip() for ln in err.strip().splitlines() if ln.strip()]
    reason = lines[-1] if lines else f"exit status {proc.returncode}"
    return Probe(name, False, reason[:160])


def probe_backend(name: str) -> Probe:
    """Try to open a context with backend `name` in a subprocess."""
    return probe_backends((name,))[name]


def available_backends() -> dict[str, str | None]:
    """Each supported backend -> None if a context opens here, else a one-line hint."""
    return {name: probe.hint for name, probe in probe_backends().items()}


def select_backend(preferred: str | None = None) -> str:
    """Decide the backend for this process and export it in PYOPENGL_PLATFORM; return its name.

    Precedence: `preferred`, then PYOPENGL_PLATFORM, then probing (EGL if it runs on a GPU, else
    OSMesa, else software EGL). Once OpenGL is imported the platform is fixed: asking for
    another one raises.
    """
    if preferred is not None and preferred not in SUPPORTED:
        raise ValueError(f"unknown backend {preferred!r}; choose one of {SUPPORTED}")
    active = active_backend()
    if active is not None:
        wanted = preferred or os.environ.get(ENV_VAR) or active
        if wanted != active or active not in SUPPORTED:
            raise RuntimeError(
                f"OpenGL is already bound to {active!r} in this process; cannot use {wanted!r}. "
                "Choose the backend before anything imports OpenGL (or pyrender)."
            )
        os.environ[ENV_VAR] = active
        return active
    if preferred is not None:
        os.environ[ENV_VAR] = preferred
        return preferred
    env = os.environ.get(ENV_VAR)
    if env:
        if env not in SUPPORTED:
            raise ValueError(f"{ENV_VAR}={env!r} is not supported; use one of {SUPPORTED}")
        return env
    name = _best_working_backend()
    os.environ[ENV_VAR] = name
    return name


def is_software(renderer: str) -> bool:
    """Whether a GL_RENDERER string names a CPU rasteriser (Mesa llvmpipe and the like)."""
    return any(word in renderer.lower() for word in SOFTWARE_RENDERERS)


def choose_backend(probes: dict[str, Probe]) -> str | None:
    """The rule: EGL on a real GPU; otherwise OSMesa if it works (faster on CPU); else software
    EGL; None if neither works."""
    egl, osmesa = probes["egl"], probes["osmesa"]
    if egl.ok and not is_software(egl.detail):
        return "egl"
    if osmesa.ok:
        return "osmesa"
    if egl.ok:
        return "egl"
    return None


def _best_working_backend() -> str:
    """The backend `choose_backend` picks from fresh probes; RuntimeError if none works."""
    probes = probe_backends(("egl", "osmesa"))
    chosen = choose_backend(probes)
    if chosen:
        return chosen
    egl, osmesa = probes["egl"], probes["osmesa"]
    raise RuntimeError(
        f"no offscreen OpenGL backend works here; egl: {egl.hint}; osmesa: {osmesa.hint}"
    )
