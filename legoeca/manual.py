"""Procedural manuals ("Synthetic LEGO"): connected models built step by step, seeded.

A manual is a pure function of (seed, config): same seed, same manual, bit for bit.
Every step is valid against the shape so far (docs/reference/conventions.md §4), and each new part
is at least half visible from the manual's camera (and does not hide the step's other parts),
so the manual image shows it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from .assembly import Assembly, Placement, Pose
from .camera import Camera
from .colors import LDRAW_COLORS
from .parts import Catalog, default_catalog
from .seeds import manual_layout_rng, remake_seed
from .visibility import view_basis, visible_shares

# Relative frequency of each kind among the parts a step adds (base plates excluded).
KIND_WEIGHTS = {
    "brick": 0.36,
    "plate": 0.30,
    "tile": 0.08,
    "slope": 0.14,
    "round": 0.07,
    "jumper": 0.03,
    "corner": 0.02,
}


MAX_STEPS = 200  # a manual's steps at most (the generator's models stall well before this)


@dataclass(frozen=True)
class ManualConfig:
    """Knobs of the procedural generator; defaults give most manuals 15-40 steps of 2-5 parts."""

    min_steps: int = 10
    max_steps: int = 45
    mean_steps: float = 27.0
    sd_steps: float = 7.0
    parts_per_step: tuple[float, ...] = (0.10, 0.24, 0.26, 0.22, 0.18)  # P(1), ..., P(5)
    max_footprint: int = 8  # longest side of a non-base part, studs
    max_height: int = 40  # plates
    max_radius: float = 12.0  # studs from the centre of the base
    image_size: int = 512
    elevation: float = 30.0
    azimuth: float = 225.0
    tries_per_part: int = 300
    min_visible: float = 0.5  # share of a new part the manual's camera must see
    #: (kind, weight) pairs that replace KIND_WEIGHTS (None: KIND_WEIGHTS); only set by
    #: configurations no dataset uses by default (the benchmark's `unseen` track)
    kind_weights: tuple[tuple[str, float], ...] | None = None

    def __post_init__(self) -> None:
        if not 1 <= self.min_steps <= self.max_steps <= MAX_STEPS:
            raise ValueError(
                f"need 1 <= min_steps <= max_steps <= {MAX_STEPS}, "
                f"got {self.min_steps}, {self.max_steps}"
            )
        p = np.asarray(self.parts_per_step)
        if p.ndim != 1 or len(p) == 0 or np.any(p < 0) or p.sum() <= 0:
            raise ValueError(f"parts_per_step must be non-negative weights, got {p.tolist()}")
        if self.kind_weights is not None:
            unknown = sorted(set(dict(self.kind_weights)) - set(KIND_WEIGHTS))
            if unknown or any(w < 0 for _, w in self.kind_weights):
                raise ValueError(
                    f"kind_weights {[list(p) for p in self.kind_weights]}: kinds must be among "
                    f"{', '.join(KIND_WEIGHTS)} and weights non-negative"
                )

    def weights_of_kinds(self) -> dict[str, float]:
        """The relative frequency of each part kind among the parts a step adds."""
        return KIND_WEIGHTS if self.kind_weights is None else dict(self.kind_weights)

    def to_dict(self) -> dict:
        """Plain JSON-able fields; ``kind_weights`` only when set, so that the manuals and
        manifests of configurations without it keep their bytes."""
        d = asdict(self)
        d["parts_per_step"] = list(self.parts_per_step)
        if self.kind_weights is None:
            del d["kind_weights"]
        else:
            d["kind_weights"] = [list(pair) for pair in self.kind_weights]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ManualConfig:
        cfg = dict(d)
        if "parts_per_step" in cfg:
            cfg["parts_per_step"] = tuple(cfg["parts_per_step"])
        if cfg.get("kind_weights") is not None:
            cfg["kind_weights"] = tuple((str(k), float(w)) for k, w in cfg["kind_weights"])
        return cls(**cfg)


@dataclass
class Step:
    """The parts one step adds, with their ground-truth poses and colours."""

    parts: list[Placement]

    def to_dict(self) -> dict:
        return {"parts": [p.to_dict() for p in self.parts]}

    @classmethod
    def from_dict(cls, d: dict) -> Step:
        return cls([Placement.from_dict(p) for p in d["parts"]])


@dataclass
class Manual:
    """A model's step-by-step instructions and the camera its images are drawn with."""

    seed: int
    steps: list[Step]
    camera: Camera
    config: ManualConfig = field(default_factory=ManualConfig)

    @property
    def placements(self) -> list[Placement]:
        return [p for s in self.steps for p in s.parts]

    def shape_before(self, k: int, catalog: Catalog | None = None) -> Assembly:
        """The ground-truth shape before step k (0-based)."""
        return Assembly.from_placements(
            [p for s in self.steps[:k] for p in s.parts], catalog, check=False
        )

    def to_dict(self) -> dict:
        return {
            "seed": self.seed,
            "camera": self.camera.to_dict(),
            "config": self.config.to_dict(),
            "steps": [s.to_dict() for s in self.steps],
        }

    @classmethod
    def from_dict(cls, d: dict) -> Manual:
        return cls(
            int(d["seed"]),
            [Step.from_dict(s) for s in d["steps"]],
            Camera.from_dict(d["camera"]),
            ManualConfig.from_dict(d.get("config", {})),
        )

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, text: str) -> Manual:
        return cls.from_dict(json.loads(text))


class _Sampler:
    """Draws parts, colours and placements for one manual from one seeded generator."""

    def __init__(self, seed: int, config: ManualConfig, catalog: Catalog) -> None:
        self.rng = manual_layout_rng(seed)
        self.cfg = config
        self.catalog = catalog
        self.pool = [
            p
            for p in catalog
            if not p.spec.baseplate and max(p.spec.footprint) <= config.max_footprint
        ]
        kinds = config.weights_of_kinds()
        w = np.array([kinds.get(p.spec.kind, 0.01) for p in self.pool])
        # within a kind, smaller parts are more common
        w = w / np.array([np.sqrt(p.spec.footprint[0] * p.spec.footprint[1]) for p in self.pool])
        counts = {k: sum(p.spec.kind == k for p in self.pool) for k in kinds}
        w = w / np.array([max(counts.get(p.spec.kind, 1), 1) for p in self.pool])
        self.weights = w / w.sum()
        self.colors = sorted(LDRAW_COLORS)
        self.basis = view_basis(config.elevation, config.azimuth)

    def n_steps(self) -> int:
        c = self.cfg
        n = int(round(self.rng.normal(c.mean_steps, c.sd_steps)))
        return int(np.clip(n, c.min_steps, c.max_steps))

    def n_parts(self) -> int:
        p = np.asarray(self.cfg.parts_per_step, dtype=float)
        return int(self.rng.choice(len(p), p=p / p.sum())) + 1

    def part_id(self) -> str:
        return self.pool[int(self.rng.choice(len(self.pool), p=self.weights))].id

    def color(self) -> int:
        return int(self.colors[int(self.rng.integers(len(self.colors)))])

    def base(self) -> Placement:
        bases = [
            p.id for p in self.catalog if p.spec.kind == "plate" and min(p.spec.footprint) >= 4
        ] + ["3001", "3020", "3034"]
        return Placement(
            bases[int(self.rng.integers(len(bases)))],
            Pose(0, 0, 0, int(self.rng.integers(2))),
            self.color(),
        )

    def place(
        self, shape: Assembly, part_id: str, color: int, step_voxels: list[np.ndarray]
    ) -> Placement | None:
        """A random valid, visible placement of the part locked on top of the shape."""
        part = self.catalog[part_id]
        free = shape.free_studs()
        if not len(free) or not len(part.antistuds):
            return None
        # prefer low studs near the middle, so models grow wide before they grow tall
        lo = free[:, 1].min()
        pref = np.exp(-(free[:, 1] - lo) / 6.0) * np.exp(
            -(free[:, 0] ** 2 + free[:, 2] ** 2) / (2 * (2 * self.cfg.max_radius / 2) ** 2)
        )
        pref = pref / pref.sum()
        for _ in range(self.cfg.tries_per_part):
            stud = free[int(self.rng.choice(len(free), p=pref))]
            yaw = int(self.rng.integers(4))
            anti = part.antistuds_at(yaw)
            a = anti[int(self.rng.integers(len(anti)))]
            hx, hz = int(stud[0] - a[0]), int(stud[2] - a[2])
            pose = Pose.from_half(hx, int(stud[1]), hz, yaw)
            if max(abs(pose.x), abs(pose.z)) > self.cfg.max_radius:
                continue
            if pose.y + part.spec.height > self.cfg.max_height:
                continue
            if shape.check(part_id, pose) is None and self._visible(shape, part, pose, step_voxels):
                return Placement(part_id, pose, color)
        return None

    def _visible(self, shape: Assembly, part, pose: Pose, step_voxels: list[np.ndarray]) -> bool:
        """The new part shows in the camera, and does not hide this step's earlier parts."""
        vox = shape.part_voxels(part, pose)
        occupied = np.concatenate([shape.occupied_voxels(), vox])
        shares = visible_shares(occupied, [vox, *step_voxels], self.basis)
        return shares[0] >= self.cfg.min_visible and all(
            s >= self.cfg.min_visible / 2 for s in shares[1:]
        )


#: a layout ends at its drawn step count, or after this many steps that placed no part
MAX_STALLS = 20
#: a layout that ends below ``min_steps`` is made again from ``seeds.remake_seed(seed, 1)``,
#: ``(seed, 2)``, ..., at most this many times; if every one ends short, the longest is kept
MAX_REMAKES = 16


def _layout(
    layout_seed: int, config: ManualConfig, catalog: Catalog
) -> tuple[list[Step], Assembly]:
    """The steps drawn from one layout seed's stream, and the shape they build: a base, then
    steps of 1-5 parts until the drawn step count or MAX_STALLS steps that placed nothing."""
    s = _Sampler(layout_seed, config, catalog)
    shape = Assembly(catalog)
    base = s.base()
    shape.add(base)
    steps = [Step([base])]
    target = s.n_steps()
    stalls = 0
    while len(steps) < target and stalls < MAX_STALLS:
        want = s.n_parts()
        kinds = [s.part_id() for _ in range(int(s.rng.integers(1, 3)))]
        colors = [s.color() for _ in kinds]
        placed: list[Placement] = []
        step_voxels: list[np.ndarray] = []
        work = shape.copy()
        for i in range(want):
            j = i % len(kinds) if s.rng.random() < 0.7 else int(s.rng.integers(len(kinds)))
            p = s.place(work, kinds[j], colors[j], step_voxels)
            if p is None:
                continue
            work.add(p, check=False)
            step_voxels.append(work.part_voxels(catalog[p.part_id], p.pose))
            placed.append(p)
        if not placed:
            stalls += 1
            continue
        shape = work
        steps.append(Step(placed))
    return steps, shape


def generate_manual(
    seed: int, config: ManualConfig | None = None, catalog: Catalog | None = None
) -> Manual:
    """The manual of a seed: a base, then steps of 1-5 parts, each valid on the shape so far.

    Its layout is drawn from the seed's own stream; one that stalls below ``min_steps`` is made
    again from the derived seeds ``remake_seed(seed, 1)``, ``(seed, 2)``, ... until one reaches
    it (the longest after MAX_REMAKES), so a manual that reaches its range keeps the bytes it
    always had, and every manual stays a pure function of its seed, which it keeps
    (docs/reference/conventions.md §6)."""
    config = config or ManualConfig()
    catalog = catalog or default_catalog()
    steps, shape = best = _layout(seed, config, catalog)
    for attempt in range(1, MAX_REMAKES + 1):
        if len(steps) >= config.min_steps:
            break
        steps, shape = _layout(remake_seed(seed, attempt), config, catalog)
        if len(steps) > len(best[0]):  # the first of the longest, when none reaches the range
            best = steps, shape
    steps, shape = best
    camera = Camera.fit_points(
        shape.vertices_ldu(),
        elevation=config.elevation,
        azimuth=config.azimuth,
        width=config.image_size,
        height=config.image_size,
    )
    return Manual(seed, steps, camera, config)
