"""The documentation points at what exists: links, paths and module names in README.md, docs/*.md
and bench/README.md, and the README's size.

- Every relative Markdown link resolves to a file or folder of the tree, and an anchor
  (`page.md#heading`) to a heading of that page, slugged as GitHub slugs them.
- Every inline code span that names a repository path (its first component is a top-level
  entry of the tree, or of the page's own folder) names one that exists; placeholders
  (`<out>`, `*`, `…`) and generated paths (GENERATED) are left alone.
- Every module the docs name (`tray_transport.x.y`, or `x.y` with x a room) exists, and a name
  after the module (`tray_transport.ros.qos.slip_events_publisher_qos`) is defined in it.
- README.md stays at most 12 KB and links every page of docs/.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md")), REPO / "bench" / "README.md"]
README_LIMIT = 12 * 1024  # bytes
ROOMS = ("model", "physics", "planning", "hearing", "learning", "data", "sim", "ros", "apps")
# Written by the tools, not in the tree: demo and collection output, the venv, colcon's folders.
GENERATED = ("demo_output/", ".venv/", "build/", "install/", "log/", "data/")

FENCE = re.compile(r"^```.*?^```", re.S | re.M)
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
CODE_SPAN = re.compile(r"`([^`\n]+)`")
PLACEHOLDER = re.compile(r"[<>*{}…$]|\.\.\.")
FILE_EXTENSION = re.compile(r"\.(py|yaml|md|msg|srv|xml|xsd|json|png|sh|txt|urdf|cfg|toml)$")


def prose(page: Path) -> str:
    """The page without its fenced blocks (commands and pictures, not references)."""
    return FENCE.sub("", page.read_text(encoding="utf-8"))


def github_slug(heading: str) -> str:
    """The anchor GitHub gives a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`|\*\*?|_(?=\w)|(?<=\w)_", "", heading.strip()).lower()  # Markdown marks, not words
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    seen: dict[str, int] = {}
    found = set()
    for heading in re.findall(r"^#{1,6} (.+)$", prose(page), re.M):
        slug = github_slug(heading)
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        found.add(slug if count == 0 else f"{slug}-{count}")
    return found


def tracked_top_level() -> set[str]:
    files = subprocess.run(["git", "ls-files"], cwd=REPO, check=True, capture_output=True, text=True).stdout
    return {line.split("/", 1)[0] for line in files.splitlines()} | {"docs", "examples"}


def page_id(page: Path) -> str:
    return str(page.relative_to(REPO))


def test_the_readme_is_at_most_12_kb_and_links_every_docs_page():
    assert len(README.read_bytes()) <= README_LIMIT, f"README.md is {len(README.read_bytes())} bytes"
    linked = {(README.parent / target.split("#")[0]).resolve() for target in LINK.findall(prose(README))}
    for page in sorted((REPO / "docs").glob("*.md")):
        assert page.resolve() in linked, f"README.md does not link {page.relative_to(REPO)}"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_relative_link_resolves(page):
    broken = []
    for target in LINK.findall(prose(page)):
        if re.match(r"[a-z]+:", target):  # https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        if not resolved.exists():
            broken.append(f"{target}: no {resolved.relative_to(REPO) if resolved.is_relative_to(REPO) else resolved}")
        elif anchor and (resolved.suffix != ".md" or anchor not in anchors(resolved)):
            broken.append(f"{target}: no heading #{anchor} in {resolved.relative_to(REPO)}")
    assert not broken, f"{page_id(page)}: broken links:\n" + "\n".join(broken)


def repo_paths(page: Path) -> list[tuple[str, list[Path]]]:
    """(as written, where it may be) for every path named in an inline code span of `page`.

    A path of the tree (its first component a tracked top-level entry), of the page's folder
    (`results/planner.json` in bench/README.md), or any other relative path with a file
    extension (`ros/draining.py`: from the tree, the page's folder or the package).
    """
    top_level = tracked_top_level()
    local = {entry.name for entry in page.parent.iterdir()} if page.parent != REPO else set()
    found = []
    for span in CODE_SPAN.findall(prose(page)):
        for word in span.split():
            word = word.rstrip(".,:;)").lstrip("(").rpartition("=")[2]  # VARIABLE=path: the path
            if PLACEHOLDER.search(word) or word.startswith(GENERATED + ("/", "~")) or "://" in word:
                continue
            first = word.split("/", 1)[0]
            if first in top_level and ("/" in word or (REPO / word).is_file() or "." in word):
                found.append((word, [REPO / word]))
            elif first in local and "/" in word:
                found.append((word, [page.parent / word]))
            elif "/" in word and FILE_EXTENSION.search(word):
                found.append((word, [REPO / word, page.parent / word, REPO / "tray_transport" / word]))
    return found


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_repository_path_named_exists(page):
    missing = [written for written, places in repo_paths(page) if not any(p.exists() for p in places)]
    assert not missing, f"{page_id(page)} names paths that do not exist: {missing}"


def module_names(page: Path) -> list[str]:
    """Dotted names of the package in inline code spans: tray_transport.x.y..., or x.y with x a room."""
    names = []
    for span in CODE_SPAN.findall(prose(page)):
        for name in re.findall(r"(?<![\w./-])([a-z_]+(?:\.[A-Za-z_]\w*)+)(?![\w/-])", span):
            if name.startswith("tray_transport."):
                names.append(name)
            elif name.split(".")[0] in ROOMS + ("resources",) and not re.search(r"\.(py|yaml|md|msg|srv|json)$", name):
                names.append("tray_transport." + name)
    return names


def definition_missing(name: str) -> str | None:
    """Why `name` (tray_transport.room.module[.attribute[.member]]) names nothing; None if it does."""
    parts = name.split(".")
    for length in range(len(parts), 0, -1):
        base = REPO.joinpath(*parts[:length])
        source = base.with_suffix(".py") if base.with_suffix(".py").is_file() else base / "__init__.py"
        if source.is_file():
            break
    else:
        return "no such module"
    if length == 1 and len(parts) > 1:  # only the package itself: no room of that name
        return "no such module"
    rest = parts[length:]
    if not rest:
        return None
    text = source.read_text(encoding="utf-8")
    defined = (
        rf"^\s*(?:class|def) {rest[0]}\b|^{rest[0]}\b\s*[:=]|^\s*import .*\b{rest[0]}\b|^from .* import .*\b{rest[0]}\b"
    )
    if not re.search(defined, text, re.M):
        return f"no {rest[0]} in {source.relative_to(REPO)}"
    if len(rest) > 1 and not re.search(rf"\b(?:def {rest[1]}\b|{rest[1]}\s*[:=]|self\.{rest[1]}\b)", text):
        return f"no {rest[1]} in {source.relative_to(REPO)}"
    return None


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_module_named_exists(page):
    missing = [f"{name}: {why}" for name in module_names(page) if (why := definition_missing(name))]
    assert not missing, f"{page_id(page)} names modules or names that do not exist:\n" + "\n".join(missing)


def test_the_checks_see_what_they_check():
    """The parsers find what the pages hold (a check that finds nothing cannot fail)."""
    assert "tray_transport/planning/" in {w for w, _ in repo_paths(REPO / "docs" / "planner.md")}
    assert "ros/draining.py" in {w for w, _ in repo_paths(REPO / "bench" / "README.md")}
    assert "tray_transport.ros.qos.slip_events_publisher_qos" in module_names(REPO / "docs" / "reliability.md")
    assert "tray_transport.model.description" in module_names(REPO / "docs" / "architecture.md")
    assert "limits" in anchors(REPO / "docs" / "planner.md")
    assert github_slug("Collection: `tray-transport collect`") == "collection-tray-transport-collect"
    assert definition_missing("tray_transport.nodes.planner") == "no such module"
    assert definition_missing("tray_transport.planning.time_search.NoSuchPlanner")
