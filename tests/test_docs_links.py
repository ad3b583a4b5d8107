"""The README is a front door (at most 150 lines, the two set-up commands), and every relative link of
the README, the CHANGELOG and docs/*.md resolves: to an existing file, and where it names an anchor in
a Markdown file, to one of that file's headings (GitHub's slugs)."""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 150

FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE = re.compile(r"^ {0,3}\[[^\]]+\]:[ \t]*<?([^\s>]+)>?", re.M)   # [name]: target
HEADING = re.compile(r"^#{1,6}[ \t]+(.+?)[ \t]*#*[ \t]*$", re.M)


def prose(text: str) -> str:
    """Markdown text without fenced code blocks (a `# comment` in a shell block is no heading)."""
    return FENCE.sub("", text)


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)        # a link in a heading keeps its text
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for h in HEADING.findall(prose(page.read_text(encoding="utf-8"))):
        s = slug(h)
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")                          # GitHub numbers repeated headings
        seen[s] = n + 1
    return out


def relative_links(page: Path) -> list[str]:
    """Targets of the inline links, images and reference definitions of ``page``, minus URLs."""
    text = INLINE_CODE.sub("", prose(page.read_text(encoding="utf-8")))
    targets = LINK.findall(text) + REFERENCE.findall(text)
    return [t for t in targets if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I)]


def broken_links(page: Path) -> list[str]:
    """Each relative link of ``page`` that names no existing file, or no heading of its target."""
    bad = []
    for target in relative_links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / unquote(path)).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target} (no file {dest})")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{target} (no heading #{anchor} in {dest.name})")
    return bad


def test_slug_by_hand():
    assert slug("Can a bound be reached? `cosim joint-check`") == "can-a-bound-be-reached-cosim-joint-check"
    assert slug("corridor8's `mpc` row over time") == "corridor8s-mpc-row-over-time"
    assert slug("2026-12-22 — the exit sprint at 0.94 v_max") == "2026-12-22--the-exit-sprint-at-094-v_max"


def test_checker_finds_broken_links(tmp_path):
    (tmp_path / "a.md").write_text("# Top\n\n## Second part\n", encoding="utf-8")
    page = tmp_path / "p.md"
    page.write_text("[ok](a.md#second-part) [img](a.md) [web](https://example.org/x.md) [self](#here)\n"
                    "[gone](missing.md) [bad anchor](a.md#third) `[code](nowhere.md)`\n"
                    "```bash\n[fenced](nowhere.md)\n# not a heading\n```\n\n## Here\n\n"
                    "[ref]: a.md\n[lost]: lost%20file.md\n", encoding="utf-8")
    bad = broken_links(page)
    assert len(bad) == 3, bad
    assert bad[0] == f"missing.md (no file {(tmp_path / 'missing.md').resolve()})"
    assert bad[1] == "a.md#third (no heading #third in a.md)"
    assert bad[2] == f"lost%20file.md (no file {(tmp_path / 'lost file.md').resolve()})"
    assert anchors(page) == {"here"}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page):
    assert broken_links(page) == [], f"{page.relative_to(ROOT)}: broken links"


def test_readme_is_a_front_door():
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= README_MAX_LINES, f"README.md has {len(text.splitlines())} lines"
    assert "make scenario NAME=corridor8" in text and "make test" in text
    linked = {t.partition("#")[0] for t in relative_links(README)}
    assert {"docs/usage.md", "docs/outputs.md", "docs/benchmarks.md", "CHANGELOG.md"} <= linked
