"""The README is a door to docs/: every page there is linked from it, and every link into
docs/ (from the README or between the pages) names a file and a heading that exist."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_anchor(m.group(1)) for m in re.finditer(r"^#+ (.+)$", page.read_text(), re.MULTILINE)}


def _links(page: Path):
    for target in LINK.findall(page.read_text()):
        if "://" in target:
            continue
        path, _, anchor = target.partition("#")
        yield (page.parent / path).resolve() if path else page, anchor


def _pages():
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]


def test_every_docs_page_is_linked_from_the_readme():
    linked = {p for p, _ in _links(ROOT / "README.md")}
    assert set(DOCS.glob("*.md")) - linked == set()


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.name)
def test_links_into_docs_resolve(page):
    for target, anchor in _links(page):
        if DOCS not in (target, *target.parents):
            continue  # links elsewhere in the repository are not this test's
        assert target.exists(), f"{page.name}: {target.relative_to(ROOT)} is missing"
        if anchor:
            assert anchor in _anchors(target), f"{page.name}: #{anchor} not in {target.name}"


def test_the_readme_stays_a_door():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 200, f"README.md has {n} lines: move the detail into a page under docs/"
