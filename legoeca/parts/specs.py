"""The 72-part vocabulary of Synthetic LEGO: ids, names, kinds, footprints, heights.

The list is docs/reference/conventions.md §2.

A spec says what a part is; `geometry.py` turns a spec into occupancy, connection points
and a mesh. Footprint is (nx, nz) studs at yaw 0; slopes fall towards +x.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PartSpec:
    """What a part is: its LDraw id, name, kind, footprint (nx, nz) in studs and height in plates.

    `shape` names the geometry builder; `studs` is False for parts with a smooth top.
    """

    id: str
    name: str
    kind: str
    footprint: tuple[int, int]
    height: int
    shape: str = "box"
    studs: bool = True
    baseplate: bool = False


def _b(id_: str, name: str, nx: int, nz: int, h: int = 3, **kw) -> PartSpec:
    return PartSpec(id_, name, "brick", (nx, nz), h, **kw)


def _p(id_: str, name: str, nx: int, nz: int, **kw) -> PartSpec:
    return PartSpec(id_, name, "plate", (nx, nz), 1, **kw)


def _t(id_: str, name: str, nx: int, nz: int) -> PartSpec:
    return PartSpec(id_, name, "tile", (nx, nz), 1, studs=False)


SPECS: tuple[PartSpec, ...] = (
    # Bricks
    _b("3005", "Brick 1 x 1", 1, 1),
    _b("3004", "Brick 1 x 2", 1, 2),
    _b("3622", "Brick 1 x 3", 1, 3),
    _b("3010", "Brick 1 x 4", 1, 4),
    _b("3009", "Brick 1 x 6", 1, 6),
    _b("3008", "Brick 1 x 8", 1, 8),
    _b("6112", "Brick 1 x 12", 1, 12),
    _b("3003", "Brick 2 x 2", 2, 2),
    _b("3002", "Brick 2 x 3", 2, 3),
    _b("3001", "Brick 2 x 4", 2, 4),
    _b("2456", "Brick 2 x 6", 2, 6),
    _b("3007", "Brick 2 x 8", 2, 8),
    _b("3245a", "Brick 1 x 2 x 2", 1, 2, 6),
    _b("772", "Brick 1 x 2 x 2 with Inside Axle Holder", 1, 2, 6),
    _b("22886", "Brick 1 x 2 x 3", 1, 2, 9),
    PartSpec("2357", "Brick 2 x 2 Corner", "corner", (2, 2), 3, shape="corner"),
    _b("87087", "Brick 1 x 1 with Stud on 1 Side", 1, 1, shape="side_stud"),
    _b("2877", "Brick 1 x 2 with Grille", 1, 2, shape="grille"),
    # Plates
    _p("3024", "Plate 1 x 1", 1, 1),
    _p("3023", "Plate 1 x 2", 1, 2),
    _p("3623", "Plate 1 x 3", 1, 3),
    _p("3710", "Plate 1 x 4", 1, 4),
    _p("3666", "Plate 1 x 6", 1, 6),
    _p("3460", "Plate 1 x 8", 1, 8),
    _p("4477", "Plate 1 x 10", 1, 10),
    _p("60479", "Plate 1 x 12", 1, 12),
    _p("3022", "Plate 2 x 2", 2, 2),
    _p("3021", "Plate 2 x 3", 2, 3),
    _p("3020", "Plate 2 x 4", 2, 4),
    _p("3795", "Plate 2 x 6", 2, 6),
    _p("3034", "Plate 2 x 8", 2, 8),
    _p("3832", "Plate 2 x 10", 2, 10),
    _p("2445", "Plate 2 x 12", 2, 12),
    _p("4282", "Plate 2 x 16", 2, 16),
    _p("3031", "Plate 4 x 4", 4, 4),
    _p("3032", "Plate 4 x 6", 4, 6),
    _p("3035", "Plate 4 x 8", 4, 8),
    _p("3030", "Plate 4 x 10", 4, 10, baseplate=True),
    _p("3029", "Plate 4 x 12", 4, 12, baseplate=True),
    _p("3958", "Plate 6 x 6", 6, 6, baseplate=True),
    _p("3036", "Plate 6 x 8", 6, 8, baseplate=True),
    _p("3033", "Plate 6 x 10", 6, 10, baseplate=True),
    _p("41539", "Plate 8 x 8", 8, 8, baseplate=True),
    PartSpec("2420", "Plate 2 x 2 Corner", "corner", (2, 2), 1, shape="corner"),
    # Tiles
    _t("3070b", "Tile 1 x 1", 1, 1),
    _t("3069b", "Tile 1 x 2", 1, 2),
    _t("63864", "Tile 1 x 3", 1, 3),
    _t("2431", "Tile 1 x 4", 1, 4),
    _t("6636", "Tile 1 x 6", 1, 6),
    _t("4162", "Tile 1 x 8", 1, 8),
    _t("3068b", "Tile 2 x 2", 2, 2),
    # Round
    PartSpec("3062b", "Brick 1 x 1 Round", "round", (1, 1), 3, shape="round"),
    PartSpec("4073", "Plate 1 x 1 Round", "round", (1, 1), 1, shape="round"),
    PartSpec("4032a", "Plate 2 x 2 Round", "round", (2, 2), 1, shape="round"),
    PartSpec("3941", "Brick 2 x 2 Round", "round", (2, 2), 3, shape="round"),
    PartSpec("4150", "Tile 2 x 2 Round", "round", (2, 2), 1, shape="round", studs=False),
    PartSpec("59900", "Brick 1 x 1 Round Cone-like", "round", (1, 1), 3, shape="cone"),
    # Slopes (high side, with studs, towards -x)
    PartSpec("3040b", "Slope 45 2 x 1", "slope", (2, 1), 3, shape="slope"),
    PartSpec("3039", "Slope 45 2 x 2", "slope", (2, 2), 3, shape="slope"),
    PartSpec("3298", "Slope 33 3 x 2", "slope", (3, 2), 3, shape="slope"),
    PartSpec("4286", "Slope 33 3 x 1", "slope", (3, 1), 3, shape="slope"),
    PartSpec("3660", "Slope 45 2 x 2 Inverted", "slope", (2, 2), 3, shape="inverted_slope"),
    PartSpec("3665", "Slope 45 2 x 1 Inverted", "slope", (2, 1), 3, shape="inverted_slope"),
    PartSpec("4460b", "Slope 75 2 x 1 x 3", "slope", (2, 1), 9, shape="slope"),
    PartSpec("60481", "Slope 65 2 x 1 x 2", "slope", (2, 1), 6, shape="slope"),
    PartSpec("85984", "Slope 30 1 x 2 x 2/3", "slope", (1, 2), 2, shape="slope", studs=False),
    PartSpec("54200", "Slope 30 1 x 1 x 2/3", "slope", (1, 1), 2, shape="slope", studs=False),
    PartSpec("15571", "Slope Curved 2 x 1", "slope", (2, 1), 3, shape="curved", studs=False),
    PartSpec(
        "37352", "Slope Curved 2 x 1 Double", "slope", (2, 1), 3, shape="double_curved", studs=False
    ),
    PartSpec("6231", "Panel 1 x 1 x 1 Corner", "slope", (1, 1), 3, shape="panel"),
    # Jumpers
    PartSpec("3794a", "Plate 1 x 2 with 1 Stud (Jumper)", "jumper", (2, 1), 1, shape="jumper"),
    PartSpec("87580", "Plate 2 x 2 with 1 Stud (Jumper)", "jumper", (2, 2), 1, shape="jumper"),
)

# Older mould numbers that name the same part.
ALIASES: dict[str, str] = {"3070": "3070b", "6141": "4073"}
