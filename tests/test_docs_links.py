"""The documentation is split over README.md and docs/, and its pages link into each other and
into the repository. A moved file or a renamed heading breaks those links without a sound, so
every relative link must name a file or folder that exists, and every #anchor a heading that the
target page has (as GitHub turns headings into anchors)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted([ROOT / "README.md", ROOT / "models" / "MODEL_CARD.md", *ROOT.glob("docs/*.md"), *ROOT.glob("sitl_configs/*/README.md")])

LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
CODE_SPAN = re.compile(r"`+[^`]*`+")
HEADING = re.compile(r"^ {0,3}#{1,6}\s+(.*?)(?:\s+#+)?\s*$")
SCHEME = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")  # http:, https:, mailto: and the like leave the repository


def prose_lines(text: str) -> list[str]:
    """The lines outside fenced code blocks: a link shown in a code sample is no link."""
    lines: list[str] = []
    fence = ""  # the marker of the open fence, if any
    for line in text.splitlines():
        stripped = line.lstrip()
        marker = stripped[:3]
        if marker in ("```", "~~~") and (not fence or marker == fence):
            fence = "" if fence else marker
            continue
        if not fence:
            lines.append(line)
    return lines


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: its text as rendered, lowercased, punctuation dropped but
    '-' and '_', spaces turned into '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading anchors on its text
    text = text.replace("`", "").lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """Every anchor the page's headings give, a repeated heading numbered -1, -2, … as GitHub does."""
    seen: dict[str, int] = {}
    found: set[str] = set()
    for line in prose_lines(page.read_text(encoding="utf-8")):
        match = HEADING.match(line)
        if match:
            base = slug(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            found.add(base if count == 0 else f"{base}-{count}")
    return found


def links(page: Path) -> list[str]:
    return [target for line in prose_lines(page.read_text(encoding="utf-8")) for target in LINK.findall(CODE_SPAN.sub("", line))]


def broken_links(page: Path, root: Path = ROOT) -> list[str]:
    """Why each relative link of the page is broken, one line per link."""
    problems = []
    for target in links(page):
        if SCHEME.match(target):
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.is_relative_to(root):
            continue  # e.g. ../shared/DESIGN.md: beside the repository, not in it
        if not resolved.exists():
            problems.append(f"{target}: {resolved.relative_to(root)} does not exist")
        elif anchor and resolved.suffix == ".md" and anchor not in anchors(resolved):
            problems.append(f"{target}: {resolved.relative_to(root)} has no heading whose anchor is #{anchor}")
    return problems


def test_the_pages_are_found() -> None:
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/operator.md", "docs/configuration.md", "docs/method.md"} <= names


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_and_anchor_resolves(page: Path) -> None:
    problems = broken_links(page)
    assert not problems, f"{page.relative_to(ROOT)} has broken links:\n  " + "\n  ".join(problems)


def test_a_broken_link_or_anchor_is_caught(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "README.md").write_text("# riskland\n")
    page = tmp_path / "docs" / "page.md"
    page.write_text(
        "# A page\n\n## The `serve` command: twice\n\n## The `serve` command: twice\n\n"
        "[ok](#the-serve-command-twice-1) [ok](../README.md#riskland) [outside](../../DESIGN.md) `[code](gone.md)`\n"
        "[gone](nowhere.md) [bad](#no-such-heading) ![gone](../README.md#nowhere)\n\n"
        "```\n[in a fence](nowhere-either.md)\n```\n"
    )
    assert broken_links(page, root=tmp_path) == [
        "nowhere.md: docs/nowhere.md does not exist",
        "#no-such-heading: docs/page.md has no heading whose anchor is #no-such-heading",
        "../README.md#nowhere: README.md has no heading whose anchor is #nowhere",
    ]
