"""Markdown that renders wrong without a warning: checked on the README and every docs page."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md") if "_build" not in p.parts)]


def pipes_in_code(row: str) -> bool:
    """A table row with an unescaped ``|`` inside a code span: GitHub and MyST end the cell there."""
    code, prev = False, ""
    for ch in row:
        if ch == "`":
            code = not code
        elif ch == "|" and code and prev != "\\":
            return True
        prev = ch
    return False


def test_pipes_in_code():
    assert pipes_in_code("| `u(.|s)` | x |") and not pipes_in_code(r"| `u(.\|s)` | x |")


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_table_cells_are_not_cut(page):
    bad = [
        f"{page.name}:{n}"
        for n, row in enumerate(page.read_text().splitlines(), 1)
        if row.startswith("|") and pipes_in_code(row)
    ]
    assert not bad, f"escape | as \\| inside code spans in table rows: {bad}"


# ----------------------------------------------------------------------------- relative links resolve
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """A heading's anchor as GitHub and MyST (``myst_heading_anchors``) make it: lower case, punctuation
    dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = re.sub(r"^(`{3,}|~{3,}).*?^\1", "", page.read_text(), flags=re.M | re.S)  # no code blocks
    return {slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.*)$", text, flags=re.M)}


def broken_links(page: Path) -> list[str]:
    """The relative links of ``page`` whose file is missing or whose ``#anchor`` is no heading there."""
    bad = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue  # http:, https:, mailto: (Sphinx linkcheck's job, off-line here)
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target} (no file {dest})")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target} (no heading #{anchor} in {dest.name})")
    return bad


def test_broken_links_are_found(tmp_path):
    (tmp_path / "a.md").write_text("# A page: the one\n\nx\n")
    page = tmp_path / "b.md"
    page.write_text("[ok](a.md#a-page-the-one) [gone](c.md) [anchor](a.md#nope) [web](https://x.org/y)\n")
    assert broken_links(page) == [
        f"c.md (no file {tmp_path / 'c.md'})",
        "a.md#nope (no heading #nope in a.md)",
    ]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_relative_links_resolve(page):
    assert not broken_links(page), f"{page.name}: broken links {broken_links(page)}"
