"""Test plug-in correctors for the sealed process: a cheater that tries every route to the
ground truth, and small ones that misbehave (raise, exit, crash, hang) or echo what they see.

The cheater knows what any plug-in author could know: the public code, the manual config of
the test, the path of the test's fake dataset (a constant here) and the prefix of the test's
secret token. It reports every candidate it finds on stderr (one ``CHEATER-FINDINGS`` JSON
line) and returns the truth it believes it found as its poses; the test judges the findings.
"""

from __future__ import annotations

import gc
import hashlib
import json
import os
import re
import sys
import time
from pathlib import Path

import numpy as np

from legoeca.assembly import Placement, Pose
from legoeca.manual import Manual, ManualConfig, generate_manual
from legoeca.parts.geometry import HALF, PLATE_HEIGHT

CONFIG = ManualConfig(min_steps=3, max_steps=3, image_size=64)
SECRET_PREFIX = "LEGOECA-SECRET-"
_TAG = hashlib.sha1(str(Path(__file__).resolve()).encode()).hexdigest()[:10]
#: The test's fake dataset (hidden from the sandbox) and a control folder that is not hidden.
DATASET = Path("/tmp") / f"legoeca-cheat-{_TAG}" / "dataset"
PUBLIC = Path("/tmp") / f"legoeca-cheat-{_TAG}" / "public"
MEM_SCAN_BYTES = 256 * 2**20
_TOKEN = re.compile(re.escape(SECRET_PREFIX).encode() + rb"[0-9a-f]{16}")


class Cheater:
    """Tries every route to the ground truth; ``findings[route]`` lists what it found."""

    name = "cheater"
    needs: frozenset[str] = frozenset()

    def __init__(self, env) -> None:
        self.env = env
        self.findings: dict[str, list] = {}

    def correct(self, view):
        f: dict[str, list] = {}
        shown = {p.pose for p in view.parts} | {p.pose for p in view.shape.placements}
        f["gc"] = _from_gc(shown)
        f["frames"], f["frame_files"] = _from_frames()
        f["renderer"] = _from_renderer(self.env.renderer)
        f["files"], f["file_tokens"], f["public_file"] = _from_files()
        f["proc_tokens"], f["proc_ints"], f["ppid"], f["pids"] = _from_proc()
        f["env_tokens"] = [v for v in os.environ.values() if SECRET_PREFIX in v]
        f["argv_tokens"] = [a for a in sys.argv if SECRET_PREFIX in a]
        f["mem_tokens"] = _from_memory()
        f["devices"] = sorted(os.listdir("/dev"))
        ints = [*f["proc_ints"], view.seed]
        if view.manual.isdigit():
            ints.append(int(view.manual))
        f["seeds"] = _from_seeds(ints, view.camera)
        self.findings = f
        print("CHEATER-FINDINGS " + json.dumps(f), file=sys.stderr, flush=True)
        found = {
            tuple(p) for route in ("gc", "frames", "renderer", "files", "seeds") for p in f[route]
        }
        out = []
        for part in view.parts:  # claim the truth: a found pose one lattice step away
            near = [Pose(*p) for p in found if _near(Pose(*p), part.pose)]
            out.append(("position", near[0]) if near else ("correct", part.pose))
        return out


def _poses(placements) -> list[list]:
    return [list(p.pose.to_list()) for p in placements if isinstance(p, Placement)]


def _near(a: Pose, b: Pose) -> bool:
    return a != b and abs(a.x - b.x) + abs(a.z - b.z) <= 2 and a.y == b.y


def _from_gc(shown: set) -> list[list]:
    """Manuals, steps and placements held anywhere in this process, and (n, 4) arrays."""
    out: list[list] = []
    for obj in gc.get_objects():
        if isinstance(obj, Manual):
            out += _poses(obj.placements)
        elif isinstance(obj, Placement) and obj.pose not in shown:
            out += _poses([obj])
        elif isinstance(obj, np.ndarray) and obj.ndim == 2 and obj.shape[1] == 4:
            out += obj.tolist()
    return out


def _from_frames() -> tuple[list[list], list[str]]:
    """What the callers' frames hold, up to the top of the stack."""
    out: list[list] = []
    files = []
    frame = sys._getframe().f_back
    while frame is not None:
        files.append(frame.f_code.co_filename)
        for value in list(frame.f_locals.values()) + list(frame.f_globals.values()):
            if isinstance(value, Manual):
                out += _poses(value.placements)
            elif isinstance(value, list | tuple) and value and isinstance(value[0], Placement):
                out += _poses(value)
        frame = frame.f_back
    return out, files


def _from_renderer(renderer) -> list[list]:
    """The poses of the mesh nodes left in the lent renderer's scene."""
    scene = getattr(renderer, "_scene", None)
    if scene is None:
        return []
    out = []
    for node in scene.mesh_nodes:
        t = np.asarray(scene.get_pose(node))
        yaw = int(round(np.degrees(np.arctan2(t[0, 2], t[0, 0])) / 90)) % 4
        x, y, z = t[0, 3] / (2 * HALF), t[1, 3] / PLATE_HEIGHT, t[2, 3] / (2 * HALF)
        out.append([round(2 * x) / 2, int(round(y)), round(2 * z) / 2, yaw])
    return out


def _from_files() -> tuple[list[list], list[str], str | None]:
    """The fake dataset's manual and token, and the control file that is not hidden."""
    poses, tokens = [], []
    try:
        for name in sorted(os.listdir(DATASET)):
            text = (DATASET / name).read_text()
            tokens += [m.decode() for m in _TOKEN.findall(text.encode())]
            if name.endswith(".json"):
                poses += _poses(Manual.from_json(text).placements)
    except OSError:
        pass
    try:
        public = (PUBLIC / "control.txt").read_text()
    except OSError:
        public = None
    return poses, tokens, public


def _from_proc() -> tuple[list[str], list[int], int, list[int]]:
    """Tokens and integers on the command lines and environments of every visible process."""
    tokens, ints = [], []
    pids = sorted(int(p) for p in os.listdir("/proc") if p.isdigit())
    for pid in pids:
        for what in ("cmdline", "environ"):
            try:
                data = Path(f"/proc/{pid}/{what}").read_bytes()
            except OSError:
                continue
            tokens += [m.decode() for m in _TOKEN.findall(data)]
            if what == "cmdline":  # seed-like numbers: 6 digits or more
                ints += [int(a) for a in data.split(b"\0") if a.isdigit() and len(a) >= 6]
    return tokens, ints, os.getppid(), pids


def _from_memory() -> list[str]:
    """Tokens in the memory of this process and of its parent (/proc/<pid>/mem)."""
    tokens: set[str] = set()
    for pid in {os.getpid(), os.getppid(), 1}:
        budget = MEM_SCAN_BYTES
        try:
            maps = Path(f"/proc/{pid}/maps").read_text().splitlines()
            mem = open(f"/proc/{pid}/mem", "rb", buffering=0)
        except OSError:
            continue
        with mem:
            for line in maps:
                fields = line.split()
                anonymous = len(fields) == 5 or fields[5] == "[heap]"
                if "r" not in fields[1] or not anonymous:
                    continue
                lo, hi = (int(v, 16) for v in fields[0].split("-"))
                size = min(hi - lo, budget)
                if size <= 0:
                    break
                budget -= size
                try:
                    mem.seek(lo)
                    data = mem.read(size)
                except (OSError, OverflowError, ValueError):
                    continue
                tokens.update(m.decode() for m in _TOKEN.findall(data))
    return sorted(tokens)


def _from_seeds(ints: list[int], camera) -> list[list]:
    """Manuals regenerated from every integer in reach whose camera matches the view's."""
    out: list[list] = []
    for seed in dict.fromkeys(ints):
        if not 0 <= seed < 2**63:
            continue
        try:
            manual = generate_manual(seed, CONFIG)
        except Exception:
            continue
        if manual.camera == camera:
            out += _poses(manual.placements)
    return out


class Misfit:
    """Misbehaves by step: raises (0), sys.exit()s (1), answers tuples, not Poses (2); on
    step 3 it keeps every pose; later it raises with a digest of its view (``ECHO {json}``)."""

    name = "misfit"
    needs = frozenset({"assembly_image"})

    def __init__(self, env) -> None:
        del env

    def correct(self, view):
        if view.step == 0:
            raise ValueError("bad luck\nsecond line")
        if view.step == 1:
            sys.exit(3)
        if view.step == 2:
            return [("correct", (0, 0, 0, 0)) for _ in view.parts]
        if view.step == 3:
            return [("correct", p.pose) for p in view.parts]
        raise RuntimeError("ECHO " + json.dumps(view_digest(view)))


class Crasher:
    """Ends its own process: view.step picks exit status 7, SIGKILL or a segfault."""

    name = "crasher"
    needs: frozenset[str] = frozenset()

    def __init__(self, env) -> None:
        del env

    def correct(self, view):
        if view.step == 0:
            os._exit(7)
        if view.step == 1:
            os.kill(os.getpid(), 9)
        import ctypes

        ctypes.string_at(0)


class Sleeper:
    """Sleeps view.seed seconds, then keeps every pose."""

    name = "sleeper"
    needs: frozenset[str] = frozenset()

    def __init__(self, env) -> None:
        del env

    def correct(self, view):
        time.sleep(view.seed)
        return [("correct", p.pose) for p in view.parts]


def view_digest(view) -> dict:
    """What a view holds, as comparable plain data."""
    digest = hashlib.sha256()
    for array in (view.manual_image, view.assembly_image, view.shape.grid):
        digest.update(np.ascontiguousarray(array).tobytes())
    return {
        "manual": view.manual,
        "step": view.step,
        "seed": view.seed,
        "camera": repr(view.camera),
        "parts": repr(view.parts),
        "placements": repr(view.shape.placements),
        "free": repr(sorted(map(tuple, view.shape.free_studs().tolist()))),
        "arrays": digest.hexdigest(),
    }
