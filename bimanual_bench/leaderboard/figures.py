"""The leaderboard's figures, SVG made with matplotlib from the entries' scores, byte for byte reproducible.

Per dataset, in ``<leaderboard>/<dataset-id>/_figures/`` (a ``_`` folder is never an entry):

* ``f1-latency.svg``: top-1 macro F1 against the online latency (median ms per frame, log axis), with the
  bootstrap interval and the Pareto front (the entries no other entry beats on both) marked;
* ``per-class-f1.svg``: every entry's per-class F1 (top-1 and top-3) as a heat map under the paper's Table I;
* ``segmental.svg``: segmental F1@50 (per-sequence) against the framewise top-1 macro F1.

``leaderboard render`` writes them and ``leaderboard verify`` compares them with what it would write, byte for byte:
the SVG carries no date, its element ids come from a fixed salt (``svg.hashsalt``), the text is drawn as paths of
matplotlib's own DejaVu Sans, and no matplotlibrc of the machine applies (the default style, then :data:`RC`). The
bytes depend on the matplotlib version, which the SVG names (``Matplotlib v3...``): :func:`made_with` reads it.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
from collections.abc import Callable
from pathlib import Path

import matplotlib
import matplotlib.style
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from ..vocab import ACTIONS
from .views import paper_f1, pareto_front, per_class_f1

FIGURES_DIR = "_figures"
RC = {
    "svg.hashsalt": "bimanual-bench",
    "svg.fonttype": "none",
    "font.family": "DejaVu Sans",
    "font.size": 8,
    "axes.titlesize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "savefig.bbox": None,
}
FIGURES: dict[str, str] = {
    "f1-latency.svg": "Top-1 macro F1 against online latency",
    "per-class-f1.svg": "Per-class F1 of every entry beside the paper's Table I",
    "segmental.svg": "Segmental F1@50 against framewise top-1 macro F1",
}
"""File name -> the figure's caption (the alt text in the READMEs and the site)."""

_MADE_WITH = re.compile(rb"Matplotlib v([0-9][^,\s\"<]*)")


def _svg(fig: Figure) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue().decode("utf-8")


def _short(name: str, n: int = 22) -> str:
    return name if len(name) <= n else name[: n - 1] + "…"


_FONT_PT = 6.5


def _label_points(ax, xs: list[float], ys: list[float], labels: list[str]) -> None:
    """Name each point beside it; a label that would overlap one placed before (higher points first) moves down
    until it is clear, with a thin line back to its point."""
    ax.autoscale_view()  # the limits as they will be drawn (the axes' place is fixed: no layout engine)
    to_pt = 72.0 / ax.get_figure().dpi
    placed: list[tuple[float, float, float, float]] = []
    for i in sorted(range(len(xs)), key=lambda i: (-ys[i], xs[i])):
        px, py = (v * to_pt for v in ax.transData.transform((xs[i], ys[i])))
        width, height = 0.6 * _FONT_PT * len(labels[i]), _FONT_PT + 1.5
        dy = 3.0
        while any(
            px + 5 < bx1 and px + 5 + width > bx0 and py + dy < by1 and py + dy + height > by0
            for bx0, by0, bx1, by1 in placed
        ):
            dy -= height
        placed.append((px + 5, py + dy, px + 5 + width, py + dy + height))
        ax.annotate(
            labels[i],
            (xs[i], ys[i]),
            xytext=(5, dy),
            textcoords="offset points",
            fontsize=_FONT_PT,
            va="bottom",
            arrowprops={"arrowstyle": "-", "lw": 0.4, "color": "0.5"} if dy < -height else None,
        )


def f1_latency(dataset_id: str, entries: list) -> Figure:
    """Top-1 macro F1 against median latency (log x); error bars: the 95 % bootstrap interval; the Pareto front as
    a step line through its entries, which are ringed."""
    fig = Figure(figsize=(7.0, 4.4))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.11, top=0.93)
    ax = fig.add_subplot()
    xs = [e.scores["latency_ms_median"] for e in entries]
    ys = [e.scores["top1_macro_f1"] for e in entries]
    lo, hi = [], []
    for e, y in zip(entries, ys):
        block = e.scores.get("bootstrap")
        interval = block["interval"] if isinstance(block, dict) else (y, y)
        lo.append(max(0.0, y - interval[0]))  # a score outside its interval (a tampered one verify reports)
        hi.append(max(0.0, interval[1] - y))
    ax.errorbar(xs, ys, yerr=[lo, hi], fmt="o", color="tab:blue", ecolor="0.6", ms=5, capsize=2, label="entry")
    front = pareto_front(list(zip(xs, ys)))
    fx, fy = [xs[i] for i in front], [ys[i] for i in front]
    ax.step(fx, fy, where="post", color="tab:red", lw=1, alpha=0.8)
    ax.plot(fx, fy, "o", mfc="none", mec="tab:red", ms=10, mew=1.5, label="Pareto front (no entry faster and better)")
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.margins(x=0.1, y=0.06)
    ax.set_xlabel("online latency, median ms per frame (log scale)")
    ax.set_ylabel("top-1 macro F1")
    ax.set_title(f"{dataset_id}: top-1 macro F1 against latency (error bars: 95 % bootstrap interval)")
    ax.legend(loc="best", fontsize=7)
    labels = [_short(e.name) + (" (batched)" if e.meta.get("latency_batched") else "") for e in entries]
    _label_points(ax, xs, ys, labels)
    return fig


def per_class_heatmap(dataset_id: str, entries: list) -> Figure:
    """Per-class F1, top-1 and top-3: the paper's Table I (real data) in the first row, then the entries ranked."""
    rows = ["paper, Table I (real data)", *(_short(e.name, 28) for e in entries)]
    height = 1.9 + 0.24 * len(rows)
    fig = Figure(figsize=(11.0, height))
    fig.subplots_adjust(left=0.17, right=0.93, bottom=0.95 / height, top=1 - 0.55 / height, wspace=0.04)
    axes = fig.subplots(1, 2, sharey=True)
    image = None
    for ax, part, title in zip(axes, ("top1", "top3"), ("top-1 F1", "top-3 F1")):
        grid = np.array([paper_f1(part), *(per_class_f1(e.scores, part) for e in entries)])
        image = ax.imshow(grid, cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto")
        for (r, c), v in np.ndenumerate(grid):
            text = f"{v:.2f}".removeprefix("0")  # .87, and 1.00 for what rounds to it
            ax.text(c, r, text, ha="center", va="center", fontsize=5.5, color="white" if v < 0.6 else "black")
        ax.axhline(0.5, color="white", lw=2)
        ax.set_xticks(range(len(ACTIONS)), ACTIONS, rotation=60, ha="right")
        ax.set_yticks(range(len(rows)), rows)
        ax.tick_params(length=0)
        ax.grid(False)
        ax.set_title(f"{title} per class")
    fig.colorbar(image, cax=fig.add_axes((0.945, 0.95 / height, 0.012, 1 - 1.5 / height)), label="F1")
    fig.suptitle(f"{dataset_id}: per-class F1 (mean over runs), entries ranked, under the paper's Table I")
    return fig


def segmental(dataset_id: str, entries: list) -> Figure:
    """Segmental F1@50 (per-sequence) against framewise top-1 macro F1; error bars: std over runs (seeds)."""
    fig = Figure(figsize=(7.0, 4.4))
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.11, top=0.93)
    ax = fig.add_subplot()
    xs = [e.scores["top1_macro_f1"] for e in entries]
    ys = [e.scores["f1@50"] for e in entries]
    xerr = [e.scores.get("top1_macro_f1_seed_std", 0.0) for e in entries]
    yerr = [e.scores.get("f1@50_seed_std", 0.0) for e in entries]
    ax.errorbar(xs, ys, xerr=xerr, yerr=yerr, fmt="o", color="tab:green", ecolor="0.6", ms=5, capsize=2)
    ax.margins(x=0.1, y=0.06)
    ax.set_xlabel("framewise top-1 macro F1")
    ax.set_ylabel("segmental F1@50 (per-sequence)")
    ax.set_title(f"{dataset_id}: segmental F1@50 against framewise F1 (error bars: std over runs)")
    _label_points(ax, xs, ys, [_short(e.name) for e in entries])
    return fig


MAKERS: dict[str, Callable[[str, list], Figure]] = {
    "f1-latency.svg": f1_latency,
    "per-class-f1.svg": per_class_heatmap,
    "segmental.svg": segmental,
}


_CACHE: dict[str, dict[str, str]] = {}
_CACHE_SIZE = 16


def _key(dataset_id: str, entries: list) -> str:
    """A digest of all the figures read: the dataset id and each entry's name, scores and latency mode."""
    doc = [dataset_id, [(e.name, bool(e.meta.get("latency_batched")), e.scores) for e in entries]]
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest() + matplotlib.__version__


def figure_svgs(dataset_id: str, entries: list) -> dict[str, str]:
    """``{file name: SVG text}`` of one dataset's figures; ``entries`` ranked best first. The same figures of the
    same scores are drawn once per process (``render`` then ``verify``, ``submit`` then the site)."""
    key = _key(dataset_id, entries)
    if key not in _CACHE:
        out = {}
        with matplotlib.style.context("default"), matplotlib.rc_context(RC):
            for name, make in MAKERS.items():
                out[name] = _svg(make(dataset_id, entries))
        while len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = out
    return dict(_CACHE[key])


def figure_files(root: Path, boards: dict[str, list], ranked: Callable[[list], list]) -> dict[Path, str]:
    """The figures ``render`` writes under ``root``, for every dataset with entries."""
    files = {}
    for dataset_id, entries in boards.items():
        if entries:
            for name, text in figure_svgs(dataset_id, ranked(entries)).items():
                files[root / dataset_id / FIGURES_DIR / name] = text
    return files


def made_with(svg: bytes | str) -> str | None:
    """The matplotlib version an SVG names (``3.11.2``), or None."""
    m = _MADE_WITH.search(svg.encode() if isinstance(svg, str) else svg)
    return m.group(1).decode() if m else None


__all__ = ["FIGURES", "FIGURES_DIR", "MAKERS", "RC", "f1_latency", "figure_files", "figure_svgs", "made_with"]
