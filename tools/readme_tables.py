"""Write a reproduce run's tables into the README, so its numbers are the command's output, never typed by hand.

    python tools/readme_tables.py [RUN_DIR] [--readme README.md] [--prefix quick] [--block NAME=FILE ...]

Replaces each block ``<!-- BEGIN generated:<prefix>-<name> -->`` … ``<!-- END generated:<prefix>-<name> -->`` of the
README with, for ``name``: ``table-ii`` (RUN_DIR/table_ii.md without its heading), ``table-i`` (RUN_DIR/table_i.md
without its heading) and ``timing`` (the run's wall time from RUN_DIR/table_ii.json and the command). A marker pair
missing from the README is an error, so a renamed section cannot silently keep old numbers. ``--block NAME=FILE``
writes a file another command produced (e.g. ``tools/benchmark_table.py``'s table), without its ``# heading``, into
block ``NAME``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path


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


def replace(text: str, name: str, content: str) -> str:
    pattern = re.compile(
        rf"(<!-- BEGIN generated:{re.escape(name)} -->\n)(?:.*?\n)?(<!-- END generated:{re.escape(name)} -->)", re.S
    )
    if not pattern.search(text):
        raise SystemExit(f"README has no block generated:{name} (markers BEGIN/END generated:{name})")
    return pattern.sub(lambda m: m.group(1) + content + "\n" + m.group(2), text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, nargs="?", help="a finished reproduce --out folder")
    p.add_argument("--readme", type=Path, default=Path("README.md"))
    p.add_argument("--prefix", default="quick", help="block name prefix (default: quick)")
    p.add_argument("--only", default="timing,table-ii,table-i", help="run blocks to write (default: all three)")
    p.add_argument("--block", action="append", default=[], metavar="NAME=FILE", help="write FILE into block NAME")
    args = p.parse_args(argv)
    text = args.readme.read_text()
    if args.run is not None:
        wanted = [n.strip() for n in args.only.split(",") if n.strip()]
        for name, content in blocks(args.run).items():
            if name in wanted:
                text = replace(text, f"{args.prefix}-{name}", content)
    for item in args.block:
        name, sep, path = item.partition("=")
        if not sep:
            raise SystemExit(f"--block expects NAME=FILE, got {item!r}")
        text = replace(text, name, _body(Path(path).read_text()))
    args.readme.write_text(text)
    print(f"{args.readme}: written from {args.run or ''} {' '.join(args.block)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
