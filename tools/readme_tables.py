"""Write a reproduce run's tables into the docs pages, so their numbers are the command's output, never typed by hand.

    python tools/readme_tables.py [RUN_DIR] [--prefix quick] [--only timing,table-ii] [--block NAME=FILE ...]
                                  [--file PAGE] [--check]

Replaces each block ``<!-- BEGIN generated:<prefix>-<name> -->`` … ``<!-- END generated:<prefix>-<name> -->`` with,
for ``name``: ``table-ii`` (RUN_DIR/table_ii.md without its heading), ``table-i`` (RUN_DIR/table_i.md without its
heading) and ``timing`` (the run's wall time from RUN_DIR/table_ii.json and the command). ``--block NAME=FILE``
writes a file another command produced (e.g. ``tools/benchmark_table.py``'s table), without its ``# heading``, into
block ``NAME``.

Each block is written where its markers are: in ``--file`` if given, else in the one page of :data:`PAGES`
(``README.md``, ``docs/*.md``, ``baselines/README.md``) that holds them, so a section can move between pages
without changing the commands that fill it. A block found in no page, or in two, is an error, so a renamed or
copied section cannot silently keep old numbers. ``--check`` writes nothing and exits 1 if a page would change.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PAGES = ("README.md", "docs/*.md", "baselines/README.md")
"""The pages that may hold generated blocks (globs relative to the repository root)."""


def _body(markdown: str) -> str:
    """A table file without its ``# heading`` line."""
    lines = markdown.strip().splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    return "\n".join(lines).strip()


def _timing(run: Path) -> str:
    doc = json.loads((run / "table_ii.json").read_text())
    t = doc["timing"]
    if t["pairs_reused"]:
        raise SystemExit(
            f"{run}: {len(t['pairs_reused'])} pairs were reused from an earlier invocation; time a fresh run"
        )
    minutes, seconds = divmod(round(t["seconds_this_invocation"]), 60)
    return (
        f"`{doc['command']}`: **{minutes} min {seconds:02d} s** wall time for {len(t['pairs_run'])} (model, fold) pairs"
    )


def blocks(run: Path) -> dict[str, str]:
    return {
        "table-ii": _body((run / "table_ii.md").read_text()),
        "table-i": _body((run / "table_i.md").read_text()),
        "timing": _timing(run),
    }


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(
        rf"(<!-- BEGIN generated:{re.escape(name)} -->\n)(?:.*?\n)?(<!-- END generated:{re.escape(name)} -->)", re.S
    )


def pages(root: Path = REPO) -> list[Path]:
    """The existing pages of :data:`PAGES` under ``root``, in that order."""
    found: list[Path] = []
    for pattern in PAGES:
        found.extend(sorted(root.glob(pattern)))
    return found


def _shown(page: Path) -> str:
    """A page's path as the messages show it: relative to the repository where it lies inside it."""
    return str(page.relative_to(REPO)) if page.is_relative_to(REPO) else str(page)


def locate(name: str, candidates: list[Path], texts: dict[Path, str]) -> Path:
    """The one page of ``candidates`` that holds block ``name``."""
    holders = [page for page in candidates if _pattern(name).search(texts[page])]
    if not holders:
        where = ", ".join(map(_shown, candidates))
        raise SystemExit(f"no page has block generated:{name} (markers BEGIN/END generated:{name}); looked in {where}")
    if len(holders) > 1:
        where = ", ".join(map(_shown, holders))
        raise SystemExit(f"block generated:{name} is in {len(holders)} pages ({where}); keep one of them")
    return holders[0]


def replace(text: str, name: str, content: str) -> str:
    pattern = _pattern(name)
    if not pattern.search(text):
        raise SystemExit(f"no block generated:{name} (markers BEGIN/END generated:{name})")
    return pattern.sub(lambda m: m.group(1) + content + "\n" + m.group(2), text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, nargs="?", help="a finished reproduce --out folder")
    p.add_argument(
        "--file", "--readme", dest="file", type=Path, help="the page to write (default: the page holding each block)"
    )
    p.add_argument("--prefix", default="quick", help="block name prefix (default: quick)")
    p.add_argument("--only", default="timing,table-ii,table-i", help="run blocks to write (default: all three)")
    p.add_argument("--block", action="append", default=[], metavar="NAME=FILE", help="write FILE into block NAME")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page would change")
    args = p.parse_args(argv)
    updates: list[tuple[str, str]] = []
    if args.run is not None:
        wanted = [n.strip() for n in args.only.split(",") if n.strip()]
        updates += [(f"{args.prefix}-{n}", content) for n, content in blocks(args.run).items() if n in wanted]
    for item in args.block:
        name, sep, path = item.partition("=")
        if not sep:
            raise SystemExit(f"--block expects NAME=FILE, got {item!r}")
        updates.append((name, _body(Path(path).read_text())))
    candidates = [args.file] if args.file is not None else pages()
    texts = {page: page.read_text() for page in candidates}
    before = dict(texts)
    for name, content in updates:
        page = locate(name, candidates, texts)
        texts[page] = replace(texts[page], name, content)
    changed = [page for page in candidates if texts[page] != before[page]]
    if args.check:
        for page in changed:
            print(f"{_shown(page)}: its generated blocks differ from {args.run or ''} {' '.join(args.block)}")
        return 1 if changed else 0
    for page in changed:
        page.write_text(texts[page])
    names = ", ".join(name for name, _ in updates)
    print(f"{', '.join(map(_shown, changed)) or 'no page'} changed; blocks written: {names or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
