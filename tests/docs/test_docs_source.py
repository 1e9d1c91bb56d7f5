"""Markdown that renders wrong without a warning: checked on the README and every docs page."""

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
