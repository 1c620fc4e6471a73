"""LDraw colour codes used by the generator, with their RGB values (LDConfig.ldr)."""

from __future__ import annotations

# code: (name, hex RGB)
LDRAW_COLORS: dict[int, tuple[str, str]] = {
    0: ("Black", "#1B2A34"),
    1: ("Blue", "#1E5AA8"),
    2: ("Green", "#00852B"),
    4: ("Red", "#B40000"),
    5: ("Dark Pink", "#D3359D"),
    10: ("Bright Green", "#58AB41"),
    14: ("Yellow", "#FAC80A"),
    15: ("White", "#F4F4F4"),
    19: ("Tan", "#D7BA8C"),
    25: ("Orange", "#D67923"),
    26: ("Magenta", "#901F76"),
    27: ("Lime", "#A5CA18"),
    70: ("Reddish Brown", "#5F3109"),
    71: ("Light Bluish Grey", "#969696"),
    72: ("Dark Bluish Grey", "#646464"),
    73: ("Medium Blue", "#7396C8"),
    85: ("Dark Purple", "#3F3691"),
    191: ("Bright Light Orange", "#FCAC00"),
    212: ("Bright Light Blue", "#9FC3E9"),
    226: ("Bright Light Yellow", "#FFEC6C"),
}


def rgb(code: int) -> tuple[float, float, float]:
    """RGB in 0..1 of an LDraw colour code; unknown codes are a clear error."""
    try:
        hex_ = LDRAW_COLORS[code][1]
    except KeyError:
        raise ValueError(f"unknown LDraw colour code {code}") from None
    return tuple(int(hex_[i : i + 2], 16) / 255.0 for i in (1, 3, 5))
