"""Every docs page the code, the READMEs and the docs cite exists, and so does every section they
cite in it (docs/README.md lists the pages).

The citation forms, as the project writes them:
- a path from the repository root, ``docs/<page>.md``, anywhere in code, comments, help texts
  and Markdown (in backticks or not);
- followed by a quoted section, ``docs/<page>.md, "Section"`` (also without the comma, in
  brackets, in single quotes, or broken over a line): a heading of that page starts with it;
- or by ``§N`` (``§N, §M``): the page has a heading ``## N. …`` (docs/reference/conventions.md);
- in Markdown, a relative link ``[text](page.md#anchor)`` or ``(#anchor)``: the file exists and
  one of its headings has that GitHub anchor.
A path followed by a comma and a capitalised bare word is refused: sections are quoted.
"""

from __future__ import annotations

import re
import subprocess
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("legoeca", "benchmark", "perf", "tests", "scripts", "docker", "docs", "Makefile")
SOURCES += ("README.md", "pyproject.toml", ".ci")
PATH = r"docs/[\w./-]+?\.md"
QUOTED = r"""["']([A-Za-z0-9][^"'\n]*(?:\n[\s#:]*[^"'\n]+)?)["']"""
CITE = re.compile(rf"({PATH})`?(?:(?:,?\s*\(?|,?\s*\n[\s#:]*)(?:{QUOTED}|(§\d+(?:, §\d+)*)))?")
BARE_SECTION = re.compile(rf"({PATH})`?, ([A-Z][a-z]+)\b")
LINK = re.compile(r"\]\(([^)\s]*)\)")
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
#: Citations another branch fixes at merge (none now: the module table of docs/ARCHITECTURE.md
#: and docs/reference/public-api.md have landed). A row file or page named here is reported by
#: `citations()` as pending instead of being checked.
PENDING_FILE_ROWS = ""
PENDING_PAGES: set[str] = set()


def _sources() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", *SOURCES],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    me = Path(__file__).resolve()  # its citations are test data
    return [ROOT / f for f in out if (ROOT / f).resolve() != me and _is_text(ROOT / f)]


def _is_text(path: Path) -> bool:
    if not path.is_file():
        return False
    if path.suffix in {".png", ".jpg", ".h5", ".pt", ".npz", ".pkl", ".gz"}:
        return False
    try:
        path.read_text()
    except UnicodeDecodeError:
        return False
    return True


@cache
def headings(page: Path) -> tuple[str, ...]:
    """The page's headings (outside code blocks), as text without the leading #s."""
    text = FENCE.sub("", page.read_text())
    return tuple(m.group(1).strip() for m in re.finditer(r"^#{1,6} (.+)$", text, re.M))


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[^\w\- ]", "", heading.lower().replace("`", ""))
    return text.replace(" ", "-")


def has_section(page: Path, section: str) -> bool:
    """A heading of the page is the section, or starts with it at a word boundary."""
    want = " ".join(re.sub(r"\n[\s#:]*", " ", section).split())
    for h in headings(page):
        h = " ".join(h.split())
        if h == want or (h.startswith(want) and not h[len(want)].isalnum()):
            return True
    return False


def _line(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _is_pending(path: Path, text: str, pos: int, target: str) -> bool:
    if target in PENDING_PAGES:
        return True
    if path.relative_to(ROOT).as_posix() != PENDING_FILE_ROWS:
        return False
    start = text.rfind("\n", 0, pos) + 1
    return text.startswith("|", start)


def citations() -> list[tuple[str, str, str | None, bool]]:
    """(where, page, section or §N or #anchor, pending) of every citation in the sources."""
    found = []
    for path in _sources():
        text = path.read_text()
        rel = path.relative_to(ROOT).as_posix()
        for m in CITE.finditer(text):
            page, section = m.group(1), m.group(2) or m.group(3)
            where = f"{rel}:{_line(text, m.start())}"
            found.append((where, page, section, _is_pending(path, text, m.start(), page)))
        if path.suffix == ".md":
            body = FENCE.sub(lambda f: "\n" * f.group(0).count("\n"), text)
            for m in LINK.finditer(body):
                target = m.group(1)
                if re.match(r"[a-z]+:", target):  # http:, mailto: …
                    continue
                file, _, frag = target.partition("#")
                dest = (path.parent / file).resolve() if file else path
                if not file.endswith(".md") and file:
                    assert dest.exists(), f"{rel}:{_line(body, m.start())}: no file {target}"
                    continue
                page = dest.relative_to(ROOT).as_posix()
                where = f"{rel}:{_line(body, m.start())}"
                found.append((where, page, f"#{frag}" if frag else None, page in PENDING_PAGES))
    return found


def problem(page: str, section: str | None) -> str | None:
    """Why a citation does not resolve, or None."""
    path = ROOT / page
    if not path.is_file():
        return f"no page {page}"
    if section is None:
        return None
    if section.startswith("#"):
        if section[1:] not in {anchor(h) for h in headings(path)}:
            return f"{page} has no heading with anchor {section}"
        return None
    if section.startswith("§"):
        for n in re.findall(r"§(\d+)", section):
            if not any(re.match(rf"{n}\. ", h) for h in headings(path)):
                return f"{page} has no section {n} ('## {n}. …')"
        return None
    if not has_section(path, section):
        return f"{page} has no heading {section!r}"
    return None


def test_every_cited_page_and_section_exists():
    found = citations()
    assert len(found) > 200, "the citation scan found too little: is the pattern broken?"
    bad = [
        f"{where}: {why}"
        for where, page, sec, pending in found
        if not pending and (why := problem(page, sec))
    ]
    assert not bad, "citations that do not resolve:\n" + "\n".join(bad)


def test_sections_are_cited_in_quotes():
    bad = []
    for path in _sources():
        text = path.read_text()
        for m in BARE_SECTION.finditer(text):
            if has_section(ROOT / m.group(1), m.group(2)) if (ROOT / m.group(1)).is_file() else 1:
                bad.append(f"{path.relative_to(ROOT)}:{_line(text, m.start())}: {m.group(0)}")
    assert not bad, 'cite a section as docs/<page>.md, "Section":\n' + "\n".join(bad)


@pytest.mark.parametrize(
    "text, page, section",
    [
        ('see docs/reference/seal.md, "Limits").', "docs/reference/seal.md", "Limits"),
        ("(docs/reference/conventions.md §4)", "docs/reference/conventions.md", "§4"),
        ('(`docs/guide/generate.md`, "Presets")', "docs/guide/generate.md", "Presets"),
        (
            '(docs/models/scanet.md, "Choosing the\n    policy")',
            "docs/models/scanet.md",
            "Choosing the\n    policy",
        ),
        (
            "# (docs/guide/cluster.md, 'Dask worker settings')",
            "docs/guide/cluster.md",
            "Dask worker settings",
        ),
        ("docs/RESULTS.md.", "docs/RESULTS.md", None),
    ],
)
def test_the_citation_forms_are_read(text, page, section):
    m = CITE.search(text)
    assert (m.group(1), m.group(2) or m.group(3)) == (page, section)
    assert problem(page, section) is None


def test_a_missing_section_or_page_is_caught():
    assert problem("docs/reference/seal.md", "No such section") is not None
    assert problem("docs/reference/conventions.md", "§9") is not None
    missing = "docs/" + "NOPE.md"
    assert problem(missing, None) == f"no page {missing}"
    assert problem("docs/reference/seal.md", "#limits") is None
    assert problem("docs/reference/seal.md", "#nope") is not None
