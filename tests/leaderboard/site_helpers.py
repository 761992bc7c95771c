"""Helpers of the site's tests: a leaderboard copy with a hostile entry, the committed boards."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from builders import REPO

LEADERBOARDS = REPO / "leaderboards"
HOSTILE_DATASET, HOSTILE_SOURCE = "bimacs-sim-v1", "template"  # a one-run entry: small to copy
PAYLOAD = '<script>window.__pwned = 1;</script><img src=x onerror="window.__pwned = 2">'
HOSTILE_META = {
    "method": f"Evil {PAYLOAD} method",
    "description": f'A description with HTML <b>bold</b>, {PAYLOAD} and "quotes" & ampersands',
    "notes": f'</td></tr></table>{PAYLOAD}<a href="javascript:window.__pwned = 3">click</a>',
    "authors": '<svg onload="window.__pwned = 4"></svg>',
    "hardware": '<iframe src="javascript:window.__pwned = 5"></iframe>',
    "preset": '"><script>window.__pwned = 6</script>',
    "paper": 'https://example.org/"><script>window.__pwned=7</script>',
}
JS_URL = "javascript:window.__pwned = 8"


def hostile_board(tmp: Path, *, code: str = "baselines/template.py") -> Path:
    """A leaderboard holding one copy of a committed entry whose ``meta.json`` carries :data:`HOSTILE_META`."""
    lb = tmp / "lb"
    target = lb / HOSTILE_DATASET / "hostile"
    shutil.copytree(LEADERBOARDS / HOSTILE_DATASET / HOSTILE_SOURCE, target)
    meta = json.loads((target / "meta.json").read_text())
    meta.update(HOSTILE_META, code=code)
    (target / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    scores = json.loads((target / "scores.json").read_text())
    scores["entry"] = "hostile"
    (target / "scores.json").write_text(json.dumps(scores, indent=2) + "\n")
    return lb
