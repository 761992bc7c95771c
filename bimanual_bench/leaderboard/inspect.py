"""Reading the leaderboards from the command line: ``leaderboard list``, ``leaderboard show ENTRY`` and the
per-fold table ``submit`` prints (each fold's test score beside its validation score, a collapsed fold flagged)."""

from __future__ import annotations

from pathlib import Path

from tabulate import tabulate

from ..errors import BimanualBenchError
from .entries import DEFAULT_LEADERBOARD, Entry, load_entries
from .official import is_practice, practice_of
from .render import ranked

FOLD_GAP = 0.15
"""A fold whose test top-1 macro F1 is this far (or more) below its validation top-1 macro F1 is flagged: a fold
that collapsed, which the pooled score hides (0.403 against a validation 0.840 showed only as 0.763 ± 0.161)."""


class EntryNotFound(BimanualBenchError, LookupError):
    """``leaderboard show`` of an entry that is not there; the message lists the entries."""


def per_fold_scores(entry: Entry) -> dict[int, dict[str, float]]:
    """Each fold's test top-1 and top-3 macro F1 of the entry's first run, as stored in its ``scores.json`` (the
    official scorer's per-fold figures, which ``verify`` re-computes)."""
    s = entry.scores
    per_fold = s["seed_runs"][0]["per_fold"] if isinstance(s.get("seed_runs"), list) else s["per_fold"]
    return {int(f): {k: v[k] for k in ("top1_macro_f1", "top3_macro_f1")} for f, v in per_fold.items()}


def fold_table(entry: Entry, per_fold: dict[int, dict[str, float]]) -> tuple[str, list[int]]:
    """The per-fold table (test beside validation, a gap of :data:`FOLD_GAP` or more flagged) and the flagged folds."""
    rows, flagged = [], []
    for f, test in sorted(per_fold.items()):
        val = entry.meta["validation"].get(str(f), {}).get("top1_macro_f1")
        gap = None if val is None else test["top1_macro_f1"] - val
        flag = gap is not None and gap <= -FOLD_GAP
        if flag:
            flagged.append(f)
        rows.append(
            [
                f"fold {f}",
                f"{test['top1_macro_f1']:.3f}",
                f"{test['top3_macro_f1']:.3f}",
                "–" if val is None else f"{val:.3f}",
                "–" if gap is None else f"{gap:+.3f}" + ("  << far below validation" if flag else ""),
            ]
        )
    headers = ["fold", "test top-1 macro F1", "test top-3 macro F1", "validation top-1", "test - validation"]
    return tabulate(rows, headers=headers, tablefmt="github", disable_numparse=True), flagged


def fold_warning(flagged: list[int]) -> str:
    """The line printed under a per-fold table with flagged folds ('' without any)."""
    if not flagged:
        return ""
    return (
        f"warning: fold(s) {flagged} score {FOLD_GAP:g} or more below their validation top-1 macro F1: a model that "
        "collapsed on its test subject? The pooled score hides it."
    )


def list_text(leaderboard: str | Path = DEFAULT_LEADERBOARD) -> str:
    """Every board and its entries, best first (practice boards marked)."""
    boards = load_entries(leaderboard)
    if not any(boards.values()):
        return f"{leaderboard}: no entries"
    parts = []
    for dataset_id in sorted(boards, key=lambda d: (is_practice(d), d)):
        entries = boards[dataset_id]
        if not entries:
            continue
        head = f"{dataset_id} ({len(entries)} entries)"
        if is_practice(dataset_id):
            head += f" - practice board, a subset of {practice_of(dataset_id)}: not comparable"
        rows = [
            [f"{dataset_id}/{e.name}", e.meta["method"], f"{e.scores['top1_macro_f1']:.3f}",
             f"{e.scores['top3_macro_f1']:.3f}", e.scores.get("runs", 1)]
            for e in ranked(entries)
        ]  # fmt: skip
        headers = ["entry", "method", "top-1 macro F1", "top-3 macro F1", "runs"]
        parts.append(head + "\n" + tabulate(rows, headers=headers, tablefmt="simple", disable_numparse=True))
    return "\n\n".join(parts) + "\n\nshow one: bimanual-bench leaderboard show DATASET/ENTRY"


def find_entry(name: str, leaderboard: str | Path = DEFAULT_LEADERBOARD) -> Entry:
    """The entry ``DATASET/ENTRY`` (or ``ENTRY`` when only one board has it)."""
    boards = load_entries(leaderboard)
    everything = [e for entries in boards.values() for e in entries]
    if "/" in name:
        found = [e for e in everything if f"{e.dataset_id}/{e.name}" == name]
    else:
        found = [e for e in everything if e.name == name]
    if len(found) == 1:
        return found[0]
    known = ", ".join(f"{e.dataset_id}/{e.name}" for e in everything) or "none"
    if found:
        raise EntryNotFound(
            f"entry {name!r} is on several boards; name one: {', '.join(f'{e.dataset_id}/{e.name}' for e in found)}"
        )
    raise EntryNotFound(f"no entry {name!r} in {leaderboard}; entries: {known}")


def show_text(entry: Entry) -> str:
    """One entry: what it is, its headline numbers, and its per-fold table beside the validation scores."""
    m, s = entry.meta, entry.scores
    lines = [f"{entry.dataset_id}/{entry.name}: {m['method']}", f"  {m['description']}"]
    if is_practice(entry.dataset_id):
        lines.append(f"  practice board (a subset of {practice_of(entry.dataset_id)}): not comparable")
    interval = s.get("bootstrap", {}).get("interval") if isinstance(s.get("bootstrap"), dict) else None
    lines += [
        f"  code {m['code']}; inputs {', '.join(k for k, v in m['inputs'].items() if v) or 'none'}; "
        f"{m['parameters']:,} parameters; seeds {m['seeds'] or 'none'}",
        f"  top-1 macro F1 {s['top1_macro_f1']:.3f}"
        + (f" (95 % interval {interval[0]:.3f}-{interval[1]:.3f})" if interval else "")
        + f", top-3 macro F1 {s['top3_macro_f1']:.3f}, F1@{{10,25,50}} {s['f1@10']:.3f} / {s['f1@25']:.3f} / "
        f"{s['f1@50']:.3f}, {s.get('runs', 1)} run(s)",
        f"  latency {m['latency_ms_median']:.3g} ms median, {m['latency_ms_p95']:.3g} ms p95 on {m['hardware']}",
        "",
        "Per fold (first run):",
    ]
    table, flagged = fold_table(entry, per_fold_scores(entry))
    lines.append(table)
    warning = fold_warning(flagged)
    return "\n".join(lines + ([warning] if warning else []))


__all__ = [
    "FOLD_GAP",
    "EntryNotFound",
    "find_entry",
    "fold_table",
    "fold_warning",
    "list_text",
    "per_fold_scores",
    "show_text",
]
