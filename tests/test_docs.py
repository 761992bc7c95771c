"""The README and the docs pages: links that lead somewhere, the two commands on the first screen, a snippet that runs.

A newcomer reads the README's first screen and runs what it says; these checks keep that true as files move.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
PAGES = [README, *sorted((REPO / "docs").glob("*.md"))]
FIRST_SCREEN = 60  # lines

_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
_HEADING = re.compile(r"^#{1,6} +(.+?) *$", re.M)
_BLOCK = re.compile(r"<!-- (BEGIN|END) generated:(\S+) -->")


def _prose(text: str) -> str:
    """The page without its code: fenced blocks and inline code spans."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown page: lower case, punctuation dropped, spaces to hyphens."""
    slugs = set()
    for heading in _HEADING.findall(_FENCE.sub("", page.read_text())):
        text = heading.replace("`", "").lower()
        slugs.add(re.sub(r"[^\w\- ]", "", text).replace(" ", "-"))
    return slugs


def _links(page: Path) -> list[str]:
    return [t for t in _LINK.findall(_prose(page.read_text())) if not re.match(r"[a-z][a-z0-9+.-]*:", t)]


def test_the_pages_exist():
    names = {p.name for p in PAGES}
    for name in ("reproducing.md", "simulator.md", "real-dataset.md", "perception.md", "performance.md", "cluster.md"):
        assert name in names, f"docs/{name} is missing"


def test_the_pages_have_relative_links():
    """A guard for the test below: were the link pattern broken, it would check nothing."""
    assert len(_links(README)) >= 10


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_leads_to_a_file(page):
    for target in _links(page):
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.relative_to(REPO)}: link {target!r} leads to {dest}, which does not exist"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest), f"{page.relative_to(REPO)}: link {target!r}: {dest.name} has no #{anchor}"


def test_the_first_screen_has_the_two_commands_and_the_first_run():
    first = "\n".join(README.read_text().splitlines()[:FIRST_SCREEN])
    for command in ("make reproduce", "make test", "make first-run"):
        assert command in first, f"README.md: {command!r} is not in its first {FIRST_SCREEN} lines"
    makefile = (REPO / "Makefile").read_text()
    for target in ("reproduce", "test", "first-run"):
        assert re.search(rf"^{target}:", makefile, re.M), f"Makefile: no target {target!r}"
    assert re.search(r"^make test\b", (REPO / ".ci" / "run").read_text(), re.M), ".ci/run does not run `make test`"


def test_every_generated_block_is_in_one_page():
    """``tools/readme_tables.py`` writes each block into the one page that holds it."""
    seen: dict[str, Path] = {}
    for page in [*PAGES, REPO / "baselines" / "README.md"]:
        marks = _BLOCK.findall(page.read_text())
        begins, ends = marks[0::2], marks[1::2]
        pairs = len(begins) == len(ends) and all(b == ("BEGIN", e[1]) and e[0] == "END" for b, e in zip(begins, ends))
        assert pairs, f"{page}: generated blocks must be BEGIN/END pairs of one name each, not nested: {marks}"
        for _, name in begins:
            assert name not in seen, f"block generated:{name} is in {seen[name]} and in {page}"
            seen[name] = page
    assert {"quick-table-ii", "quick-table-i", "benchmarks", "comparison"} <= set(seen)


def _readme_snippet() -> str:
    prose = README.read_text().split("## Evaluate your own classifier", 1)[1]
    return prose.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_readme_snippet_is_at_most_15_lines():
    assert len(_readme_snippet().splitlines()) <= 15


def test_the_readme_snippet_runs_as_written(tmp_path, monkeypatch, sim_mini, capsys):
    """The README's classifier snippet, unchanged, on the mini dataset (the session cache already holds it)."""
    monkeypatch.chdir(tmp_path)
    exec(compile(_readme_snippet(), str(README), "exec"), {})
    assert "macro avg" in capsys.readouterr().out
    assert (tmp_path / "runs" / "always-idle.npz").is_file()


def test_the_readme_snippet_writes_only_where_git_ignores():
    """Run from the repository root, the snippet's files (the predictions, the score command's report folder) land
    in an ignored folder, not beside README.md."""
    import re
    import subprocess

    paths = re.findall(r'save\("([^"]+)"\)', _readme_snippet())
    assert paths == ["runs/always-idle.npz"]
    for path in [paths[0], paths[0].replace(".npz", "_report/report.json")]:
        assert subprocess.run(["git", "check-ignore", "-q", path], cwd=REPO).returncode == 0, path
