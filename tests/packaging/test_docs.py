"""The documentation stays inside the repository: links resolve, nothing points outside, and no
tracker numbers.

- Every relative Markdown link and image in README.md and docs/**/*.md names an existing file
  (or folder) inside the repository; a link with an anchor into a Markdown file names one of
  its headings (GitHub's slug rule); no http(s) or other absolute web links.
- No text file of the repository names a path outside it (the sibling ``shared`` folder, the
  machine's work folder).
- No tracker issue numbers in the .py, .md, .yaml and .yml files, nor a bare ``#<number>`` in
  the Markdown prose.

Each check is a function returning the problems it finds; the ``test_*_detects_*`` tests feed
it bad input, so a check that could never fail would show there.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".cfg", ".ini", ".txt", ".sh", ".json"}
"""Files scanned for paths outside the repository."""
ISSUE_SUFFIXES = {".py", ".md", ".yaml", ".yml"}
"""Files scanned for issue numbers."""

# Written so that this file does not match its own patterns.
OUTSIDE_PATH = re.compile(r"\.\./+share[d]\b|\bshare[d]/+paper\b|/wor[k]/")
"""A path that leaves the repository: the sibling shared folder or the machine's work folder."""
ISSUE_NUMBER = re.compile(r"[Ii]ssues? ?#?\d+")
"""An issue number: "issue" or "issues" (either case), an optional space and ``#``, digits."""
BARE_NUMBER_REF = re.compile(r"(?<![\w&#/])#\d+\b")
"""A bare ``#3`` in Markdown prose (after code and link targets are removed)."""

FENCE = re.compile(r"^(\s*)(`{3,}|~{3,})")
INLINE_CODE = re.compile(r"(`+)(.+?)\1")
LINK = re.compile(r"!?\[(?:[^\]\[]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+[\"'(][^)]*)?\)")
REF_DEFINITION = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
HTML_TARGET = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']*)["']""", re.I)
HTML_ID = re.compile(r"""<[^>]*\b(?:id|name)\s*=\s*["']([^"']+)["']""", re.I)
HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
WEB = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")
"""A target with a scheme (http:, https:, mailto:, …): not a path in the repository."""


def repo_files() -> list[Path]:
    """Tracked files plus untracked ones git does not ignore (new files count before a commit)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=ROOT,
            capture_output=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the file list comes from git ls-files")
    names = [n for n in out.decode("utf-8").split("\0") if n]
    return sorted(ROOT / n for n in names if (ROOT / n).is_file())


def markdown_files() -> list[Path]:
    """README.md and every Markdown file under docs/."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def without_code(text: str) -> list[str]:
    """The lines of ``text`` with fenced blocks blanked and inline code spans removed."""
    lines, fence = [], ""
    for line in text.splitlines():
        m = FENCE.match(line)
        if fence:
            if m and m.group(2)[0] == fence[0] and len(m.group(2)) >= len(fence):
                fence = ""
            lines.append("")
            continue
        if m:
            fence = m.group(2)
            lines.append("")
            continue
        lines.append(INLINE_CODE.sub("", line))
    return lines


def github_slug(heading: str) -> str:
    """GitHub's anchor of a heading: lowercase, punctuation but ``-`` and ``_`` dropped, each
    space a ``-`` (inline code, links and HTML tags reduced to their text first)."""
    text = INLINE_CODE.sub(r"\2", heading)
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)
    text = re.sub(r"<[^>]+>", "", text)
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def anchors(text: str) -> set[str]:
    """Every anchor of a Markdown text: its headings' slugs (a repeat gets ``-1``, ``-2``, …, as
    on GitHub) and explicit ``id``/``name`` attributes."""
    seen: dict[str, int] = {}
    out: set[str] = set()
    fence = ""
    for line in text.splitlines():
        m = FENCE.match(line)
        if fence or m:
            if m and (not fence or m.group(2)[0] == fence[0]):
                fence = "" if fence else m.group(2)
            continue
        out.update(HTML_ID.findall(line))
        h = HEADING.match(line)
        if h:
            slug = github_slug(h.group(2))
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def link_targets(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every inline link or image, reference definition and HTML
    ``href``/``src`` outside code."""
    found = []
    for i, line in enumerate(without_code(text), start=1):
        found += [(i, t) for t in LINK.findall(line)]
        found += [(i, t) for t in HTML_TARGET.findall(line)]
        found += [(i, t) for t in REF_DEFINITION.findall(line)]
    return found


def web_links(text: str) -> list[str]:
    """Targets with a scheme (``https://…``, ``mailto:…``): links to outside the repository."""
    return [f"line {i}: {t}" for i, t in link_targets(text) if WEB.match(t)]


def link_problems(text: str, path: Path, root: Path = ROOT) -> list[str]:
    """Relative links of ``text`` (the content of ``path``) that do not resolve inside ``root``."""
    problems = []
    for i, target in link_targets(text):
        if WEB.match(target):
            continue  # web_links reports these
        where = f"{path.name}:{i}: {target!r}"
        file_part, _, anchor = target.partition("#")
        if not file_part:
            dest = path
        elif file_part.startswith("/"):
            dest = root / file_part.lstrip("/")
        else:
            dest = path.parent / file_part
        dest = dest.resolve()
        if not dest.is_relative_to(root.resolve()):
            problems.append(f"{where} leaves the repository")
            continue
        if not dest.exists():
            problems.append(f"{where}: no such file")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text("utf-8")):
            problems.append(f"{where}: no heading with anchor #{anchor} in {dest.name}")
    return problems


def outside_paths(text: str) -> list[str]:
    """Lines of ``text`` naming a path outside the repository."""
    return [
        f"line {i}: {line.strip()}"
        for i, line in enumerate(text.splitlines(), start=1)
        if OUTSIDE_PATH.search(line)
    ]


def issue_numbers(text: str, markdown: bool = False) -> list[str]:
    """Lines of ``text`` with an issue number; in Markdown also a bare ``#<number>`` in the
    prose (code spans, code blocks and link targets are not prose)."""
    lines = text.splitlines()
    found = {i for i, line in enumerate(lines) if ISSUE_NUMBER.search(line)}
    if markdown:
        for i, line in enumerate(without_code(text)):
            # link targets may hold anchors such as #3-section: not prose
            if BARE_NUMBER_REF.search(re.sub(r"\]\([^)]*\)", "]", line)):
                found.add(i)
    return [f"line {i + 1}: {lines[i].strip()}" for i in sorted(found)]


def _read(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


# ------------------------------------------------------------------ the repository's files


@pytest.mark.parametrize("path", markdown_files(), ids=_rel)
def test_markdown_links_resolve_inside_the_repository(path: Path) -> None:
    problems = link_problems(_read(path), path)
    assert not problems, "broken links:\n" + "\n".join(problems)


def test_markdown_has_no_web_links() -> None:
    found = [f"{_rel(p)} {w}" for p in markdown_files() for w in web_links(_read(p))]
    assert not found, "links to outside the repository:\n" + "\n".join(found)


def test_no_path_points_outside_the_repository() -> None:
    found = [
        f"{_rel(p)} {hit}"
        for p in repo_files()
        if p.suffix in TEXT_SUFFIXES
        for hit in outside_paths(_read(p))
    ]
    assert not found, "paths outside the repository:\n" + "\n".join(found)


def test_no_issue_numbers() -> None:
    found = [
        f"{_rel(p)} {hit}"
        for p in repo_files()
        if p.suffix in ISSUE_SUFFIXES
        for hit in issue_numbers(_read(p), markdown=p.suffix == ".md")
    ]
    assert not found, "issue numbers:\n" + "\n".join(found)


def test_the_model_page_is_linked_from_the_readme() -> None:
    targets = [t for _, t in link_targets(_read(ROOT / "README.md"))]
    assert "docs/model.md" in targets


# ------------------------------------------------------------------ the checks can fail


def test_github_slug() -> None:
    assert github_slug("Where the code differs from the paper") == (
        "where-the-code-differs-from-the-paper"
    )
    assert github_slug("Heading error, 6.7 arcmin (result 1): reproduced") == (
        "heading-error-67-arcmin-result-1-reproduced"
    )
    assert github_slug("The `lqg` agent_name [link](x.md)") == "the-lqg-agent_name-link"
    assert anchors("# A\n## A\n```\n# not a heading\n```\n") == {"a", "a-1"}


def test_link_check_detects_broken_links(tmp_path: Path) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "other.md").write_text("# Some heading\n", encoding="utf-8")
    page = tmp_path / "docs" / "page.md"
    text = (
        "[ok](other.md#some-heading) [self](#top) ![img](missing.png)\n"
        "# Top\n"
        "[bad anchor](other.md#nope) [gone](nothing.md) [out](../../elsewhere.md)\n"
        "`[in code](nothing.md)`\n"
        "```\n[in a block](nothing.md)\n```\n"
    )
    page.write_text(text, encoding="utf-8")
    problems = link_problems(text, page, root=tmp_path)
    assert len(problems) == 4, problems
    assert any("missing.png" in p for p in problems)
    assert any("#nope" in p for p in problems)
    assert any("nothing.md" in p and "no such file" in p for p in problems)
    assert any("leaves the repository" in p for p in problems)


def test_web_link_check_detects_web_links() -> None:
    text = "[a](https://example.org) ![b](http://example.org/x.png) [c](docs/x.md)\n"
    assert len(web_links(text)) == 2


def test_outside_path_check_detects_outside_paths() -> None:
    dots = ".."
    text = f"see {dots}/{'shared'}/paper/x.md\nfrom /{'work'}/main/x\nshared path, docs/model.md\n"
    assert [h.split(":")[0] for h in outside_paths(text)] == ["line 1", "line 2"]


def test_issue_check_detects_issue_numbers() -> None:
    word = "issue"
    text = f"fixed in {word} #2\n{word.title()}s 5 and 6\nthe issue that asked\n"
    assert len(issue_numbers(text)) == 2
    md = "as asked (#3)\n[link](x.md#3-section) `#4` colour\n"
    assert len(issue_numbers(md, markdown=True)) == 1
