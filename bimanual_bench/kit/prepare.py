"""Preparing a KIT dataset root: a streaming parse into the benchmark's cache, and an anomaly report.

:func:`read_usable` (the lenient mode of :func:`bimanual_bench.kit.read_dataset`, ``strict=False``) reads every
usable recording of a (possibly partial) tree, one recording at a time (only the recordings' arrays stay in memory,
never the JSON), and fills a :class:`PrepareReport`:

- **what is missing** — stores that are absent, recordings of the 540 that are absent, and per recording the parts
  it lacks (``3d_objects``, ``spatial_relations``, ground truth, ``metadata.csv``). A recording enters the dataset
  only with ``3d_objects``, ``spatial_relations`` and ground truth;
- **frame-count mismatches** between the modalities, ``frameCount`` of ``metadata.csv`` and the labels (the last key
  frame + 1): reported, and the recording is left out (a data error, never hidden);
- per frame: a **missing hand** or **duplicate hands**, **non-finite boxes** (NaN or ±inf), **unknown class names**
  (such a frame is read as an empty frame) and other bad frame files;
- **null labels** per hand (the paper's protocol skips these frames; the fixed-labels dataset id applies
  :data:`~bimanual_bench.kit.labels.KNOWN_LABEL_FIXES` and says which hands it fixed);
- **15 fps recordings**, with where the rate came from: ``metadata.csv``, or — when the RGB-D store (which holds the
  ``metadata.csv`` files) was not downloaded — *inferred* (:func:`infer_fps`: 30 fps for subjects 2–6; for
  subject 1 from its frame count against its task's typical count), or *assumed* when nothing can be compared.
  The report always says which.

:func:`tree_fingerprint` is a cheap digest (names, sizes and mtimes of the files the reader uses; no file is
opened) that the cache of a root stores, so a changed tree is read again. ``bimanual-bench prepare``
(:func:`bimanual_bench.data.prepare`) puts a root into the cache of :func:`bimanual_bench.data.load_dataset` and
prints the report.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import re
import statistics
from collections import Counter, defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .. import vocab
from ..errors import KitFormatError
from ..recording import Recording, parse_key
from .labels import UNLABELLED, apply_label_fixes, decode_labels, read_labels
from .metadata import read_metadata
from .paths import (
    DERIVED_DIR,
    GROUND_TRUTH_DIR,
    MODALITIES,
    RGBD_DIR,
    ground_truth_path,
    list_frames,
    metadata_path,
)
from .recording_io import read_recording

PREPARE_VERSION = 2
"""Version of the reader and report behind a prepared cache (bump when either changes what is cached)."""

READ_MODALITIES = ("3d_objects", "spatial_relations")
GROUND_TRUTH = "ground_truth"
METADATA = "metadata.csv"
EXPECTED_RECORDINGS = 6 * 9 * 10

FPS_METADATA = "metadata.csv"
FPS_INFERRED = "inferred"
FPS_ASSUMED = "assumed"

_UNKNOWN_CLASS = re.compile(r"unknown class_name (.+?); expected")
_FRAME_NAME = re.compile(r"^frame_\d+\.json$")


# --- fingerprint -------------------------------------------------------------------------------------------------


def _entries(path: str) -> list[os.DirEntry]:
    try:
        with os.scandir(path) as it:
            return sorted(it, key=lambda e: e.name)
    except (FileNotFoundError, NotADirectoryError):
        return []


def _hash_files(h, path: str, *, only: frozenset[str] | None = None) -> int:
    n = 0
    for e in _entries(path):
        if only is not None and e.name not in only:
            continue
        try:
            st = e.stat() if e.is_file() else None
        except OSError:  # a symbolic-link loop: hashed by name, and the reader reports it
            st = None
        if st is not None:
            h.update(f"{e.name}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
            n += 1
        else:
            h.update(f"{e.name}/\n".encode())
    return n


def tree_fingerprint(root: str | os.PathLike) -> str:
    """A digest of the names, sizes and mtimes of the files the reader uses (no file is opened).

    Covers ``3d_objects``, ``spatial_relations``, the ground truth and the ``metadata.csv`` files (not the PNG
    frames), and the names of every recording's folders, so any added, removed or rewritten file changes it.
    """
    root = os.fspath(root)
    h = hashlib.sha256(f"fingerprint {PREPARE_VERSION}\n".encode())
    for store in (DERIVED_DIR, GROUND_TRUTH_DIR, RGBD_DIR):
        base = os.path.join(root, store)
        h.update(f"[{store}]\n".encode())
        for s in _entries(base):
            if not s.is_dir():
                continue
            for t in _entries(s.path):
                if not t.is_dir():
                    if store == GROUND_TRUTH_DIR:
                        pass
                    continue
                if store == GROUND_TRUTH_DIR:
                    h.update(f"{s.name}/{t.name}\n".encode())
                    _hash_files(h, t.path)
                    continue
                for k in _entries(t.path):
                    if not k.is_dir():
                        continue
                    h.update(f"{s.name}/{t.name}/{k.name}\n".encode())
                    for m in _entries(k.path):
                        h.update(f"{m.name}\n".encode())
                        if store == DERIVED_DIR and m.name in READ_MODALITIES:
                            _hash_files(h, m.path)
                        elif store == RGBD_DIR and m.name in ("rgb", "depth"):
                            _hash_files(h, m.path, only=frozenset((METADATA,)))
    return h.hexdigest()[:24]


# --- the report --------------------------------------------------------------------------------------------------


@dataclass
class RecordingReport:
    """What preparing one recording found."""

    key: str
    included: bool = False
    frames: int | None = None
    fps: float | None = None
    fps_source: str | None = None  # FPS_METADATA, FPS_INFERRED or FPS_ASSUMED
    files: dict[str, int] = field(default_factory=dict)  # modality -> frame files
    metadata_frames: int | None = None
    label_frames: dict[str, int] = field(default_factory=dict)  # hand -> last key frame + 1
    missing: list[str] = field(default_factory=list)  # parts this recording lacks
    problems: list[str] = field(default_factory=list)  # why it was left out
    count_mismatch: dict[str, int] = field(default_factory=dict)  # source -> frame count, when they disagree
    missing_hand: list[list] = field(default_factory=list)  # [frame, hand]
    duplicate_hands: list[list] = field(default_factory=list)  # [frame, hand, count]
    nan_boxes: list[int] = field(default_factory=list)  # frames with a non-finite (NaN, ±inf) bounding_box
    nan_past_boxes: list[int] = field(default_factory=list)  # frames with a non-finite past_bounding_box
    unknown_class: list[list] = field(default_factory=list)  # [frame, class_name] (the frame is read as empty)
    bad_frames: list[list] = field(default_factory=list)  # [frame, reason] of other unreadable frames
    null_labels: dict[str, int] = field(default_factory=dict)  # hand -> null frames (after any fix)
    fixed_labels: list[str] = field(default_factory=list)  # hands whose nulls KNOWN_LABEL_FIXES filled

    @classmethod
    def from_dict(cls, d: dict) -> RecordingReport:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


HANDS_BY_CLASS = {vocab.RIGHT_HAND: "right_hand", vocab.LEFT_HAND: "left_hand"}


@dataclass
class PrepareReport:
    """What preparing a dataset root found (see the module docstring)."""

    root: str = ""
    dataset: str = ""
    fixed_labels: bool = False
    stores: dict[str, bool] = field(default_factory=dict)
    recordings: list[RecordingReport] = field(default_factory=list)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PrepareReport:
        return cls(
            root=d.get("root", ""),
            dataset=d.get("dataset", ""),
            fixed_labels=bool(d.get("fixed_labels")),
            stores=dict(d.get("stores", {})),
            recordings=[RecordingReport.from_dict(r) for r in d.get("recordings", [])],
        )

    @property
    def included(self) -> list[str]:
        return [r.key for r in self.recordings if r.included]

    @property
    def excluded(self) -> dict[str, list[str]]:
        return {r.key: r.problems for r in self.recordings if not r.included}

    def anomalies(self) -> dict[str, dict]:
        """Every finding by category → ``{key: detail}`` (only non-empty entries)."""
        out: dict[str, dict] = defaultdict(dict)
        for r in self.recordings:
            for name in (
                "missing_hand",
                "duplicate_hands",
                "nan_boxes",
                "nan_past_boxes",
                "unknown_class",
                "bad_frames",
                "null_labels",
                "fixed_labels",
                "count_mismatch",
                "missing",
            ):
                value = getattr(r, name)
                if value:
                    out[name][r.key] = value
            if r.included and r.fps == 15:
                out["fps_15"][r.key] = r.fps_source
            if r.included and r.fps_source in (FPS_INFERRED, FPS_ASSUMED):
                out["fps_" + r.fps_source][r.key] = r.fps
            if not r.included:
                out["excluded"][r.key] = r.problems
        return dict(out)

    def warnings(self) -> list[str]:
        """Short lines for what a user of the loaded dataset must know (left-out recordings, guessed frame rates)."""
        lines = []
        excluded = self.excluded
        if excluded:
            lines.append(
                f"{len(excluded)} recording(s) under {self.root} left out of {self.dataset} "
                f"(e.g. {next(iter(excluded))}: {'; '.join(next(iter(excluded.values())))}); "
                "run 'bimanual-bench prepare --root DIR' for the full report"
            )
        guessed = [r for r in self.recordings if r.included and r.fps_source in (FPS_INFERRED, FPS_ASSUMED)]
        if guessed:
            n15 = sum(r.fps == 15 for r in guessed)
            lines.append(
                f"{len(guessed)} recording(s) have no metadata.csv (part of the RGB-D store bimacs_rgbd_data): "
                f"their frame rate was inferred ({n15} at 15 fps; see 'bimanual-bench prepare'); download "
                "bimacs_rgbd_data for the exact rates"
            )
        return lines

    def text(self, *, limit: int = 10) -> str:
        """The human-readable report ``bimanual-bench prepare`` prints."""
        lines = []
        n = len(self.recordings)
        inc = self.included
        label = "with KNOWN_LABEL_FIXES applied" if self.fixed_labels else "labels as published, null frames skipped"
        lines.append(f"{self.dataset} from {self.root} ({label})")
        lines.append(f"recordings found: {n}; usable (3d_objects + spatial_relations + ground truth): {len(inc)}")
        frames = sum(r.frames or 0 for r in self.recordings if r.included)
        files = sum(sum(r.files.get(m, 0) for m in READ_MODALITIES) for r in self.recordings if r.included)
        lines.append(f"frames: {frames}; JSON frame files read: {files}")

        def keys_line(title: str, items: list[str]) -> None:
            if not items:
                return
            more = f" … and {len(items) - limit} more" if len(items) > limit else ""
            lines.append(f"  {title} ({len(items)}): {', '.join(items[:limit])}{more}")

        lines.append("\nWhat is missing")
        absent_stores = [s for s, present in self.stores.items() if not present]
        if absent_stores:
            lines.append(f"  stores absent: {', '.join(absent_stores)}")
        if n < EXPECTED_RECORDINGS:
            per_subject = Counter(parse_key(r.key)[0] for r in self.recordings)
            counts = ", ".join(f"subject {s}: {per_subject.get(s, 0)}/90" for s in range(1, 7))
            lines.append(f"  recordings absent: {EXPECTED_RECORDINGS - n} of {EXPECTED_RECORDINGS} ({counts})")
        by_part: dict[str, list[str]] = defaultdict(list)
        for r in self.recordings:
            for part in r.missing:
                by_part[part].append(r.key)
        for part in (*READ_MODALITIES, GROUND_TRUTH, METADATA):
            keys_line(f"without {part}", by_part.get(part, []))
        if not absent_stores and n >= EXPECTED_RECORDINGS and not by_part:
            lines.append("  nothing")

        lines.append("\nAnomalies")
        an = self.anomalies()
        found = False

        def section(title: str, name: str, fmt) -> None:
            nonlocal found
            entries = an.get(name, {})
            if not entries:
                return
            found = True
            lines.append(f"  {title}: {len(entries)} recording(s)")
            for i, (key, value) in enumerate(entries.items()):
                if i == limit:
                    lines.append(f"    … and {len(entries) - limit} more")
                    break
                lines.append(f"    {key}: {fmt(value)}")

        def frames_fmt(frames: list) -> str:
            shown = ", ".join(str(f) for f in frames[:limit])
            return f"{len(frames)} frame(s): {shown}{' …' if len(frames) > limit else ''}"

        def pairs_fmt(items: list) -> str:
            shown = ", ".join(
                f"{a} ({b})" if len(rest) == 0 else f"{a} ({b} ×{rest[0]})" for a, b, *rest in items[:limit]
            )
            return f"{len(items)} frame(s): {shown}{' …' if len(items) > limit else ''}"

        section(
            "frame-count mismatches (left out)", "count_mismatch", lambda d: ", ".join(f"{k} {v}" for k, v in d.items())
        )
        section("frames missing a hand", "missing_hand", pairs_fmt)
        section("frames with duplicate hands", "duplicate_hands", pairs_fmt)
        section("frames with non-finite boxes (NaN or ±inf)", "nan_boxes", frames_fmt)
        section("frames with non-finite past boxes (NaN or ±inf)", "nan_past_boxes", frames_fmt)
        section("unknown class names (frame read as empty)", "unknown_class", pairs_fmt)
        section("other bad frame files (frame read as empty)", "bad_frames", pairs_fmt)
        section(
            "null labels (frames skipped in training and scoring)",
            "null_labels",
            lambda d: ", ".join(f"{h} {c} frame(s)" for h, c in d.items()),
        )
        section("null labels filled by KNOWN_LABEL_FIXES", "fixed_labels", lambda hands: ", ".join(hands))
        section(
            "15 fps recordings",
            "fps_15",
            lambda src: f"from {src}" if src == FPS_METADATA else f"{src} from frame counts",
        )
        section("frame rate inferred (no metadata.csv; see infer_fps)", "fps_inferred", lambda fps: f"{fps:g} fps")
        section(
            "frame rate assumed (no metadata.csv, no reference to infer from)",
            "fps_assumed",
            lambda fps: f"{fps:g} fps",
        )
        other = {k: v for k, v in self.excluded.items() if k not in an.get("count_mismatch", {})}
        if other:
            found = True
            lines.append(f"  left out: {len(other)} recording(s)")
            for i, (key, problems) in enumerate(other.items()):
                if i == limit:
                    lines.append(f"    … and {len(other) - limit} more")
                    break
                lines.append(f"    {key}: {'; '.join(problems)}")
        if not found:
            lines.append("  none")
        return "\n".join(lines)


# --- reading -----------------------------------------------------------------------------------------------------


def _count_frame_files(path: Path) -> int:
    try:
        with os.scandir(path) as it:
            return sum(1 for e in it if _FRAME_NAME.match(e.name))
    except (FileNotFoundError, NotADirectoryError):
        return 0


@dataclass
class _Scan:
    report: RecordingReport
    frames: dict[str, list[int]] = field(default_factory=dict)
    metadata_fps: float | None = None
    keyframes: tuple[list, list] | None = None


def _scan(root: Path, key: str) -> _Scan:
    """Pass 1 for one recording: listings, metadata and raw ground truth (cheap: no frame file is opened)."""
    rep = RecordingReport(key=key)
    scan = _Scan(rep)
    for m in MODALITIES:
        folder = root / DERIVED_DIR / Path(*key.split("/")) / m
        if not folder.is_dir():
            if m in READ_MODALITIES:
                rep.missing.append(m)
            continue
        if m in READ_MODALITIES:
            try:
                scan.frames[m] = list_frames(root, key, m)
            except KitFormatError as exc:
                rep.problems.append(str(exc))
                continue
            rep.files[m] = len(scan.frames[m])
        else:
            rep.files[m] = _count_frame_files(folder)
    meta_file = metadata_path(root, key, "rgb")
    if meta_file.is_file():
        try:
            md = read_metadata(meta_file)
        except KitFormatError as exc:
            rep.problems.append(f"unreadable metadata.csv: {exc}")
            md = {}
        if isinstance(md.get("frameCount"), int):
            rep.metadata_frames = md["frameCount"]
        if isinstance(md.get("fps"), int) and md["fps"] > 0:
            scan.metadata_fps = float(md["fps"])
    else:
        rep.missing.append(METADATA)
    gt = ground_truth_path(root, key)
    if gt.is_file():
        try:
            right, left = read_labels(gt)
        except KitFormatError as exc:
            rep.problems.append(f"bad ground truth: {exc}")
        else:
            scan.keyframes = (right, left)
            rep.label_frames = {h: kf[-1] + 1 for h, kf in zip(vocab.HANDS, (right, left))}
    else:
        rep.missing.append(GROUND_TRUTH)
    # the frame counts every source gives must agree
    counts: dict[str, int] = {m: len(f) for m, f in scan.frames.items()}
    if rep.metadata_frames is not None:
        counts["metadata.csv frameCount"] = rep.metadata_frames
    for h, n in rep.label_frames.items():
        counts[f"labels {h}"] = n
    if len(set(counts.values())) > 1:
        rep.count_mismatch = counts
        rep.problems.append("frame counts disagree: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    elif counts:
        n = next(iter(counts.values()))
        rep.frames = n
        for m, frames in scan.frames.items():
            if frames != list(range(n)):
                have = set(frames)
                gap = next((t for t in range(n) if t not in have), None)
                rep.problems.append(f"{m} frame files are not frames 0..{n - 1} (first missing: frame_{gap}.json)")
    for part in rep.missing:
        if part != METADATA:
            rep.problems.append(f"no {part}")
    return scan


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def infer_fps(scans: list[_Scan]) -> None:
    """Fill ``fps``/``fps_source`` of every scanned recording (see the module docstring).

    ``metadata.csv`` when present. Otherwise: subjects 2–6 are at 30 fps (the 83 recordings at 15 fps are subject
    1's); a subject-1 recording is at 15 fps when it has fewer frames than the median of its task at 30 fps (from
    recordings with a known rate, else subjects 2–6), since a 15 fps recording of the same action has about half
    the frames (on the simulated dataset this separates subject 1's rates exactly). Without any recording of its
    task to compare with, 15 fps is *assumed* for subject 1 (83 of its 90 recordings are), 30 for the others.
    """
    reference: dict[str, list[float]] = defaultdict(list)  # task -> frame counts at 30 fps
    fallback: dict[str, list[float]] = defaultdict(list)  # task -> frame counts of subjects 2..6 without metadata
    for s in scans:
        subject, task, _ = parse_key(s.report.key)
        n = s.report.frames
        if s.metadata_fps is not None:
            s.report.fps, s.report.fps_source = s.metadata_fps, FPS_METADATA
            if n:
                reference[task].append(n * 30.0 / s.metadata_fps)
        elif n and subject != 1:
            fallback[task].append(float(n))
    for s in scans:
        if s.report.fps_source is not None:
            continue
        subject, task, _ = parse_key(s.report.key)
        n = s.report.frames
        if subject != 1:
            s.report.fps, s.report.fps_source = 30.0, FPS_INFERRED
            continue
        ref = _median(reference.get(task, [])) or _median(fallback.get(task, []))
        if not n or ref is None:
            s.report.fps, s.report.fps_source = 15.0, FPS_ASSUMED
            continue
        s.report.fps, s.report.fps_source = (15.0 if n < ref else 30.0), FPS_INFERRED


def fix_labels(recording: Recording) -> tuple[Recording, list[str]]:
    """The recording with :data:`KNOWN_LABEL_FIXES` applied, and the hands that changed."""
    if recording.label_keyframes is None:
        return recording, []
    new, fixed = [], []
    for hand, kf in zip(vocab.HANDS, recording.label_keyframes, strict=True):
        out = apply_label_fixes(recording.key, hand, kf, file=recording.key)
        if out != list(kf):
            fixed.append(hand)
        new.append(out)
    if not fixed:
        return recording, []
    labels = np.stack([decode_labels(kf, recording.num_frames, hand=h) for h, kf in zip(vocab.HANDS, new)])
    return dataclasses.replace(recording, labels=labels, label_keyframes=(tuple(new[0]), tuple(new[1]))), fixed


def _frame_anomalies(rec: Recording, rep: RecordingReport) -> None:
    t = rec.num_frames
    skipped = {s.frame for s in rec.skipped}
    for s in rec.skipped:
        m = _UNKNOWN_CLASS.search(s.reason)
        if s.reason.startswith("unknown class_name") and m:
            name = m.group(1)
            rep.unknown_class.append([s.frame, name.strip("'\"")])
        else:
            rep.bad_frames.append([s.frame, s.reason])
    frame_of = np.repeat(np.arange(t), rec.counts)
    for cls, hand in HANDS_BY_CLASS.items():
        per_frame = np.bincount(frame_of[rec.class_ids == cls], minlength=t)
        for f in np.flatnonzero(per_frame == 0).tolist():
            if f not in skipped:
                rep.missing_hand.append([f, hand])
        for f in np.flatnonzero(per_frame > 1).tolist():
            rep.duplicate_hands.append([f, hand, int(per_frame[f])])
    rep.missing_hand.sort()
    rep.duplicate_hands.sort()
    if len(rec.boxes):
        rep.nan_boxes = np.unique(frame_of[~np.isfinite(rec.boxes).all(axis=1)]).tolist()
        rep.nan_past_boxes = np.unique(frame_of[~np.isfinite(rec.past_boxes).all(axis=1)]).tolist()
    if rec.labels is not None:
        for h, hand in enumerate(vocab.HANDS):
            nulls = int((rec.labels[h] == UNLABELLED).sum())
            if nulls:
                rep.null_labels[hand] = nulls


def read_usable(
    root: Path,
    keys: list[str],
    *,
    fixed_labels: bool = False,
    progress: bool = True,
    report: PrepareReport | None = None,
) -> list[Recording]:
    """Every usable recording of ``keys`` under ``root`` (sorted), read one at a time; ``report`` is filled.

    The tree reader's lenient mode: call it as :func:`bimanual_bench.kit.read_dataset` ``(root, strict=False)``,
    which checks the root and lists ``keys`` first. Raises :class:`KitFormatError` when none is usable (naming why).
    """
    report = report if report is not None else PrepareReport()
    report.root = str(root)
    report.fixed_labels = fixed_labels
    report.stores = {s: (root / s).is_dir() for s in (DERIVED_DIR, GROUND_TRUTH_DIR, RGBD_DIR)}
    scans = [_scan(root, key) for key in keys]
    infer_fps(scans)
    report.recordings = [s.report for s in scans]
    total = sum(sum(s.report.files.get(m, 0) for m in READ_MODALITIES) for s in scans if not s.report.problems)
    recordings = []
    with tqdm(total=total, desc=f"preparing {root.name or root}", unit="file", disable=not progress) as bar:
        for s in scans:
            rep = s.report
            if rep.problems:
                continue
            try:
                rec = read_recording(root, rep.key, fps=rep.fps, skip_bad_frames=True)
                if rec.fps != rep.fps:  # the reader's metadata.csv wins
                    rep.fps = rec.fps
                if fixed_labels:
                    rec, rep.fixed_labels = fix_labels(rec)
            except KitFormatError as exc:
                rep.problems.append(str(exc))
                continue
            finally:
                bar.update(sum(rep.files.get(m, 0) for m in READ_MODALITIES))
            _frame_anomalies(rec, rep)
            rep.included = True
            recordings.append(rec)
    if not recordings:
        reasons = Counter(p for s in scans for p in s.report.problems[:1])
        common = "; ".join(f"{c} × {p}" for p, c in reasons.most_common(3))
        raise KitFormatError(
            f"none of the {len(keys)} recordings under this root is usable ({common}); a recording needs "
            "3d_objects, spatial_relations and ground truth (bimanual-bench download --modalities "
            "3d_objects,spatial_relations,ground_truth)",
            file=str(root),
        )
    return recordings


__all__ = [
    "PREPARE_VERSION",
    "PrepareReport",
    "RecordingReport",
    "fix_labels",
    "infer_fps",
    "read_usable",
    "tree_fingerprint",
]
