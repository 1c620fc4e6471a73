"""Environment report for `legoeca doctor`: versions and which offscreen GL backends work here."""

from __future__ import annotations

import os
import platform
from importlib import metadata

from legoeca.render.backend import (
    ENV_VAR,
    SUPPORTED,
    choose_backend,
    is_software,
    probe_backends,
)

# (distribution name, label, what to do when it is missing)
PACKAGES = (
    ("numpy", "numpy", "pip install numpy"),
    ("trimesh", "trimesh", "pip install trimesh"),
    ("pyrender", "pyrender", "pip install --no-deps pyrender==0.1.45 (see Makefile)"),
    ("PyOpenGL", "PyOpenGL", "pip install PyOpenGL==3.1.10"),
    ("h5py", "h5py", "pip install h5py"),
    ("torch", "torch", "optional, for the corrector: pip install torch==2.13.0"),
)


def _version(dist: str, hint: str) -> str:
    """Installed version of a distribution, read from its metadata (nothing is imported)."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return f"missing ({hint})"


def doctor_report(probes: dict | None = None) -> list[tuple[str, str]]:
    """(label, value) rows: Python, package versions, each GL backend's status, the one used."""
    rows = [("python", f"{platform.python_version()} ({platform.python_implementation()})")]
    rows += [(label, _version(dist, hint)) for dist, label, hint in PACKAGES]
    probes = probe_backends(SUPPORTED) if probes is None else probes
    for name, probe in probes.items():
        rows.append((f"backend {name}", f"ok: {probe.detail}" if probe.ok else f"no: {probe.hint}"))
    rows.append(("backend used", _backend_used(probes)))
    return rows


def backend_works(probes: dict) -> bool:
    """Whether the backend a Renderer here would use opens a context (`doctor --check`)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return env in SUPPORTED and probes[env].ok
    return choose_backend(probes) is not None


def _backend_used(probes: dict) -> str:
    """Which backend a Renderer here would use, and why (without binding this process)."""
    env = os.environ.get(ENV_VAR)
    if env:
        note = "" if env in SUPPORTED and probes[env].ok else " (does not work here!)"
        return f"{env} (from {ENV_VAR}){note}"
    chosen = choose_backend(probes)
    if chosen is None:
        return "none: install one of the backends above"
    if chosen == "osmesa":
        return "osmesa (no GPU: faster than EGL on a software rasteriser)"
    if is_software(probes["egl"].detail):
        return "egl (software; OSMesa unavailable)"
    return "egl (GPU)"


def format_doctor(rows: list[tuple[str, str]] | None = None) -> str:
    """The report as aligned, printable text."""
    rows = doctor_report() if rows is None else rows
    width = max(len(label) for label, _ in rows)
    return "\n".join(f"{label:<{width}}  {value}" for label, value in rows)
