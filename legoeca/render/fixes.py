"""Patches that pyrender 0.1.45 needs on numpy 2 and on PyOpenGL >= 3.1.5 with OSMesa.

Import this module (or call `import_pyrender`) instead of importing pyrender directly, so that
every process, joblib/loky workers included, gets the same fixes:

* numpy 2 removed `np.infty`, which pyrender still uses (mesh bounds): the alias is restored
  at import time, the one unavoidable module-level patch.
* PyOpenGL's OSMesa platform returns a fresh ctypes pointer object from every
  `GetCurrentContext()` call. Those objects hash alike but never compare equal, so every
  per-context cache keyed on them misses: pyrender compiles and links its shaders again on every
  frame (and never frees them), and PyOpenGL's per-context stores grow without bound.
  `patch_osmesa_context` makes the lookup return the context address as a plain int, the way
  the EGL/GLX platforms already do.
* pyrender's EGL platform calls `eglTerminate` when one renderer is deleted. All renderers of
  a process share the EGL display, so that kills every other live renderer's context
  (EGL_BAD_DISPLAY on its next call). `patch_egl_terminate` only destroys the renderer's own
  context and leaves the display initialised for the life of the process.
"""

from __future__ import annotations

import ctypes
from types import ModuleType

import numpy as np

from legoeca.render.backend import select_backend


def patch_numpy_aliases() -> None:
    """Restore `np.infty` (removed in numpy 2.0) for pyrender."""
    if "infty" not in np.__dict__:
        np.infty = np.inf


patch_numpy_aliases()


def patch_osmesa_context() -> bool:
    """Make OSMesa's current-context lookup return a stable int; True if OSMesa is in use.

    Must run after `OpenGL.platform` is imported (it binds the platform); idempotent.
    """
    import OpenGL.platform as gl_platform

    platform = gl_platform.PLATFORM
    if type(platform).__module__.rsplit(".", 1)[-1] != "osmesa":
        return False
    if getattr(gl_platform.GetCurrentContext, "restype", None) is ctypes.c_void_p:
        return True
    # Indexing a CDLL makes a new function object, so the raw OSMesaGetCurrentContext (typed
    # OSMesaContext) that other code may use is left as it is.
    lookup = platform.OSMesa["OSMesaGetCurrentContext"]
    lookup.restype = ctypes.c_void_p
    lookup.argtypes = []
    for target in (platform.__dict__, vars(gl_platform)):
        target["GetCurrentContext"] = lookup
        target["CurrentContextIsValid"] = lookup
    return True


def patch_egl_terminate() -> None:
    """Stop pyrender's EGL renderers from terminating the display that they all share."""
    from pyrender.platforms import egl

    if getattr(egl.EGLPlatform.delete_context, "_keeps_display", False):
        return

    def delete_context(self: egl.EGLPlatform) -> None:
        from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

        if self._egl_display is not None and self._egl_context is not None:
            eglMakeCurrent(self._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
            eglDestroyContext(self._egl_display, self._egl_context)
        self._egl_context = None
        self._egl_display = None

    delete_context._keeps_display = True
    egl.EGLPlatform.delete_context = delete_context


def import_pyrender(backend: str | None = None) -> ModuleType:
    """Select the backend, apply every fix, then import and return pyrender."""
    name = select_backend(backend)  # raises if OpenGL is already bound to another backend
    import OpenGL.platform  # noqa: F401  (binds the platform chosen above)

    patch_osmesa_context()
    import pyrender

    if name == "egl":  # importing pyrender.platforms.egl installs the EGL platform: EGL only
        patch_egl_terminate()
    return pyrender
