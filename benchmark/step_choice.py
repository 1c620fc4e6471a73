"""Which steps of a run the report draws pictures of (docs/guide/benchmark.md, "Report").

``--step-pictures`` names the rule: ``browse`` (the default) draws every step a person looks
at, where anything went wrong or changed, plus a sample of the rest; ``all`` draws every step;
``none`` draws nothing. The rule is a pure function of per_part.csv and the run seed, so the
same run always gets the same pictures, and runs compared side by side (same manuals, same
seed) sample the same quiet steps.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from legoeca.seeds import picture_sampled

if TYPE_CHECKING:  # the CLI imports the rule names; pandas comes with the tables
    import pandas as pd

RULES = ("browse", "all", "none")
DEFAULT_RULE = "browse"
SAMPLE_ONE_IN = 10  # browse: 1 in 10 of the steps where nothing went wrong
#: the side of a thumbnail in pixels, per rule (at most the run's image size): browse draws
#: fewer, smaller pictures (docs/guide/benchmark.md, "Report")
THUMBS = {"browse": 128, "all": 256, "none": 0}
#: how a rule's thumbnails are encoded: JPEG quality of the noisy copy, whether renders are
#: palette PNGs (lossless, as renders have under 256 colours), and whether a picture equal to
#: another of its step is left out for it (benchmark.steps.SHARED); ``all`` is as before
_ENCODING = {"browse": (40, True, True), "all": (60, False, False), "none": (60, False, False)}
#: a step index from before the rules (steps.json version 1) drew every step
OLD_RULE = "all"


def eventful_steps(df: pd.DataFrame) -> set[tuple[str, int]]:
    """The (manual, step) pairs where a part was wrong before or after correction, changed
    status, or the corrector's claim (``pred_status``) was not its true status: every step
    with a fix, a break, a part still wrong or a wrong claim."""
    bad = (
        (df["asm_correct"].astype(int) == 0)
        | (df["cor_correct"].astype(int) == 0)
        | (df["asm_status"] != df["cor_status"])
        | (df["pred_status"] != df["asm_status"])
    )
    hits = df.loc[bad, ["manual", "step"]].drop_duplicates()
    return {(str(m), int(k)) for m, k in zip(hits["manual"], hits["step"], strict=True)}


def chosen_steps(df: pd.DataFrame, rule: str, run_seed: int) -> dict[str, list[int]]:
    """Per manual of per_part.csv ``df``, the sorted steps whose pictures ``rule`` draws
    (``browse``: :func:`eventful_steps` and 1 in :data:`SAMPLE_ONE_IN` of the others, by
    :func:`legoeca.seeds.picture_sampled`; a manual's id is its seed)."""
    if rule not in RULES:
        raise ValueError(f"step pictures rule must be one of {RULES}, got {rule!r}")
    steps = df[["manual", "step"]].drop_duplicates()
    pairs = sorted({(str(m), int(k)) for m, k in zip(steps["manual"], steps["step"], strict=True)})
    events = eventful_steps(df) if rule == "browse" else set()

    def drawn(m: str, k: int) -> bool:
        if rule != "browse":
            return rule == "all"
        return (m, k) in events or picture_sampled(int(run_seed), int(m), k, SAMPLE_ONE_IN)

    out: dict[str, list[int]] = {}
    for m, k in pairs:
        out.setdefault(m, [])
        if drawn(m, k):
            out[m].append(k)
    return out


def encoding(rule: str) -> dict:
    """The encoding of ``rule``'s thumbnails: ``{"quality": JPEG quality, "palette": bool,
    "share": bool}``."""
    quality, palette, share = _ENCODING[rule]
    return {"quality": quality, "palette": palette, "share": share}


def rule_note(rule: str) -> str:
    """What the report says of a step ``rule`` did not draw."""
    what = {
        "browse": "only steps where a part was wrong, changed or mis-claimed, and 1 in "
        f"{SAMPLE_ONE_IN} of the others, were drawn",
        "none": "no step pictures were drawn",
        "all": "every step was drawn",
    }[rule]
    return (
        f"Picture not drawn ({what}). Draw every step with `legoeca-bench report RUN "
        "--step-pictures all`."
    )
