"""Choose PyOpenGL's offscreen platform (EGL or OSMesa) before OpenGL is imported.

PyOpenGL binds its platform once per process, at `import OpenGL.platform`, from the
`PYOPENGL_PLATFORM` environment variable; pyrender reads the same variable when it opens a
context. So the choice is made here, written to the environment (where joblib/loky workers
inherit it), and never changed afterwards in the same process.
"""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from dataclasses import dataclass

ENV_VAR = "PYOPENGL_PLATFORM"
SUPPORTED = ("egl", "osmesa")
# Probe order when nothing is requested. EGL first: on Mesa it is as fast as OSMesa once the
# OSMesa context fix is in, it gets real framebuffers, and it uses a GPU when there is one.
PROBE_ORDER = ("egl", "osmesa")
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


def probe_backend(name: str) -> Probe:
    """Try to open a context with backend `name` in a subprocess (a failure cannot hurt us)."""
    if name not in SUPPORTED:
        return Probe(name, False, f"not one of {', '.join(SUPPORTED)}")
    if ctypes.util.find_library(_LIBRARIES[name]) is None:
        return Probe(name, False, f"lib{_LIBRARIES[name]} not found")
    env = {**os.environ, ENV_VAR: name}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_CODE],
            env=env,
            capture_output=True,
            text=True,
            timeout=_PROBE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        return Probe(name, False, f"context creation hung for {_PROBE_TIMEOUT_S:.0f} s")
    if proc.returncode == 0:
        lines = proc.stdout.strip().splitlines()
        return Probe(name, True, lines[-1] if lines else "")
    err = [ln.strip() for ln in proc.stderr.strip().splitlines() if ln.strip()]
    reason = err[-1] if err else f"exit status {proc.returncode}"
    return Probe(name, False, reason[:160])


def available_backends() -> dict[str, str | None]:
    """Each supported backend -> None if a context opens here, else a one-line hint."""
    return {name: probe_backend(name).hint for name in SUPPORTED}


def select_backend(preferred: str | None = None) -> str:
    """Decide the backend for this process and export it in PYOPENGL_PLATFORM; return its name.

    Precedence: `preferred`, then PYOPENGL_PLATFORM, then the first of PROBE_ORDER whose probe
    succeeds. Once OpenGL is imported the platform is fixed: asking for another one raises.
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
    hints = []
    for name in PROBE_ORDER:
        probe = probe_backend(name)
        if probe.ok:
            os.environ[ENV_VAR] = name
            return name
        hints.append(f"{name}: {probe.hint}")
    raise RuntimeError("no offscreen OpenGL backend works here; " + "; ".join(hints))
