"""The part catalog: every part's derived geometry, looked up by LDraw id."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache, cached_property

import numpy as np
import trimesh

from . import geometry
from .specs import ALIASES, SPECS, PartSpec


class UnknownPart(KeyError):
    """An LDraw id that is not in the 72-part vocabulary."""

    def __str__(self) -> str:
        return f"unknown part id {self.args[0]!r} (see `legoeca parts`)"


@dataclass(frozen=True, eq=False)
class Part:
    """A part with its geometry: voxels, studs, anti-studs, side points, symmetry and mesh.

    Arrays are local at yaw 0; `*_at(yaw)` give them rotated (precomputed for the 4 yaws).
    """

    spec: PartSpec
    voxels: np.ndarray
    studs: np.ndarray
    antistuds: np.ndarray
    side_points: np.ndarray
    yaw_classes: tuple[int, int, int, int]
    _rot: dict = field(default_factory=dict, repr=False)

    @classmethod
    def build(cls, spec: PartSpec) -> Part:
        vox = geometry.voxels(spec)
        stud = geometry.studs(spec, vox)
        anti = geometry.antistuds(spec, vox)
        side = geometry.side_points(spec)
        part = cls(spec, vox, stud, anti, side, geometry.yaw_classes(vox, stud, anti, side))
        for yaw in range(4):
            part._rot[yaw] = (
                geometry.rotate_voxels(vox, yaw),
                geometry.rotate_points(stud, yaw),
                geometry.rotate_points(anti, yaw),
            )
        return part

    @property
    def id(self) -> str:
        return self.spec.id

    def voxels_at(self, yaw: int) -> np.ndarray:
        return self._rot[yaw % 4][0]

    def studs_at(self, yaw: int) -> np.ndarray:
        return self._rot[yaw % 4][1]

    def antistuds_at(self, yaw: int) -> np.ndarray:
        return self._rot[yaw % 4][2]

    def yaws_equivalent(self, a: int, b: int) -> bool:
        """Whether yaw indices a and b give the same geometry under this part's symmetry."""
        return self.yaw_classes[a % 4] == self.yaw_classes[b % 4]

    @property
    def distinct_yaws(self) -> list[int]:
        """One representative yaw per symmetry class."""
        return sorted(set(self.yaw_classes))

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        return geometry.mesh(self.spec, self.voxels, self.studs, self.side_points)

    @property
    def keypoint(self) -> tuple[float, float, float]:
        """The point whose position is compared: the top centre, in LDU
        (docs/reference/conventions.md §1)."""
        return (0.0, self.spec.height * geometry.PLATE_HEIGHT, 0.0)

    def to_record(self) -> dict:
        """The JSON record `legoeca parts` prints."""
        lo, hi = self.mesh.bounds
        return {
            "id": self.spec.id,
            "name": self.spec.name,
            "kind": self.spec.kind,
            "footprint": list(self.spec.footprint),
            "height_plates": self.spec.height,
            "bbox_ldu": {
                "min": [round(float(v), 3) for v in lo],
                "max": [round(float(v), 3) for v in hi],
            },
            "yaw_classes": list(self.yaw_classes),
            "studs": len(self.studs),
            "antistuds": len(self.antistuds),
            "voxels": len(self.voxels),
            "baseplate": self.spec.baseplate,
        }


class Catalog:
    """All parts of the vocabulary, by LDraw id (aliases such as 3070 -> 3070b accepted)."""

    def __init__(self, specs: tuple[PartSpec, ...] = SPECS) -> None:
        self._parts = {s.id: Part.build(s) for s in specs}

    def __getitem__(self, part_id: str) -> Part:
        key = ALIASES.get(part_id, part_id)
        try:
            return self._parts[key]
        except KeyError:
            raise UnknownPart(part_id) from None

    def __contains__(self, part_id: str) -> bool:
        return ALIASES.get(part_id, part_id) in self._parts

    def __iter__(self):
        return iter(self._parts.values())

    def __len__(self) -> int:
        return len(self._parts)

    @property
    def ids(self) -> list[str]:
        return list(self._parts)


@cache
def default_catalog() -> Catalog:
    """The built-in procedural catalog (built once per process; it is immutable)."""
    return Catalog()
