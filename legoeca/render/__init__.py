"""Offscreen rendering of LEGO scenes: manual-style images, depth and instance masks.

Importing this package does not import OpenGL; the backend is chosen when the first
`Renderer` is made (see `backend.select_backend`).
"""

from legoeca.render.backend import available_backends, select_backend
from legoeca.render.renderer import Renderer, RenderItem, RenderResult

__all__ = ["Renderer", "RenderItem", "RenderResult", "available_backends", "select_backend"]
