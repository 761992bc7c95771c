"""``bimanual-bench sim ...``: the simulated dataset on the command line.

- ``bimanual-bench sim generate --out DIR [--dataset bimacs-sim-v2] [--seed N] [--force] [--processes N]
  [--keys KEY ...] [--rgbd [--recordings KEY,KEY,...]]`` writes
  the dataset's KIT tree (progress bar; atomic: nothing is left half-written). With ``--rgbd`` the recordings
  (``--recordings``, or all written ones) also get rendered RGB-D frames, ``2d_objects``, ``hand_pose`` and
  ``true_3d_objects`` (:mod:`bimanual_bench.sim.render`), written into the tree once it is complete.
- ``bimanual-bench sim stats [--dataset ID] [--seed N] [--json]`` prints each action's share of labelled frames and
  median segment length, overall and per task, beside the real figures the calibration used.
- ``bimanual-bench sim box-stats [--dataset ID] [--recordings N] [--frames F]`` renders recordings, runs stage 2 on
  them and prints its boxes beside the dataset's noise model's, by state (:mod:`bimanual_bench.sim.box_stats`).
- ``bimanual-bench sim list`` lists the dataset ids.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from ..errors import BimanualBenchError
from ..registry import DEFAULT_DATASET, SIM_DATASETS, SPECS, get_sim_spec


def _generate(args: argparse.Namespace) -> int:
    from .writer import generate_kit_tree

    ds = get_sim_spec(args.dataset).sim  # an unknown id fails before anything is touched
    recordings = [k for k in (args.recordings or "").split(",") if k]
    if recordings and not args.rgbd:
        raise BimanualBenchError("--recordings selects the recordings to render; it needs --rgbd")
    if recordings:
        from .datasets import check_keys

        check_keys(args.dataset, recordings)
        if args.keys is None:
            args.keys = recordings
        elif set(recordings) - set(args.keys):
            raise BimanualBenchError(f"--recordings {sorted(set(recordings) - set(args.keys))} are not among --keys")
    start = time.perf_counter()
    out = generate_kit_tree(
        args.out,
        args.dataset,
        seed=args.seed,
        force=args.force,
        progress=not args.quiet,
        processes=args.processes,
        keys=args.keys,
    )
    n = len(args.keys) if args.keys else len(get_sim_spec(args.dataset).sim.keys)
    print(f"wrote {n} recordings of {args.dataset} to {out} in {time.perf_counter() - start:.1f} s")
    if args.rgbd:
        from .render import render_recording

        start = time.perf_counter()
        seed = ds.seed if args.seed is None else args.seed
        todo = recordings or list(args.keys or ds.keys)
        for key in todo:
            render_recording(out, key, seed=seed, noise=ds.noise, progress=not args.quiet)
        print(f"rendered {len(todo)} recordings (RGB-D, 2d_objects, hand_pose, true_3d_objects) in "
              f"{time.perf_counter() - start:.1f} s")  # fmt: skip
    return 0


def _fmt_share(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.2f}"


def _table(rows: list[dict]) -> str:
    from tabulate import tabulate

    body = []
    for r in rows:
        ratio = r["sim_median"] / r["real_median"] if r["real_median"] and r["sim_median"] else None
        body.append(
            [
                r["action"],
                _fmt_share(r["real_share"]),
                _fmt_share(r["sim_share"]),
                f"{100 * (r['sim_share'] - r['real_share']):+.2f}",
                "-" if r["real_median"] is None else f"{r['real_median']:g}",
                "-" if r["sim_median"] is None else f"{r['sim_median']:g}",
                "-" if ratio is None else f"{ratio:.2f}",
                "ok" if r["share_ok"] and r["median_ok"] else "OFF",
            ]
        )
    headers = ["action", "real %", "sim %", "diff pp", "real median", "sim median", "ratio", "within"]
    return tabulate(body, headers=headers, disable_numparse=True, stralign="right")


def _stats(args: argparse.Namespace) -> int:
    from .stats import MEDIAN_FACTOR, SHARE_TOLERANCE, dataset_label_statistics, realism_report

    name, ds = args.dataset, get_sim_spec(args.dataset).sim
    start = time.perf_counter()
    report = realism_report(dataset_label_statistics(args.dataset, seed=args.seed))
    report["dataset"] = args.dataset
    report["seed"] = ds.seed if args.seed is None else args.seed
    report["seconds"] = round(time.perf_counter() - start, 3)
    if args.json:
        json.dump(report, sys.stdout, indent=2)
        print()
        return 0
    print(
        f"{name} (seed {report['seed']}): {report['recordings']} recordings, {report['labelled_frames']} labelled "
        f"frames counted like the real file (each hand's last segment left out); computed in {report['seconds']} s."
    )
    print(
        f"Real figures: the calibration table (bimanual_bench/sim/calibration.py). Realism: share within "
        f"+-{100 * SHARE_TOLERANCE:g} pp, median within x{MEDIAN_FACTOR:g}.\n"
    )
    print("All tasks")
    print(_table(report["overall"]))
    for task, rows in report["tasks"].items():
        sets = report["action_sets"][task]
        print(f"\n{task}  (action set {'equals' if sets['equal'] else 'DIFFERS FROM'} the real one)")
        print(_table(rows))
    print(f"\nrealistic: {'yes' if report['realistic'] else 'NO'}")
    return 0


def _box_stats(args: argparse.Namespace) -> int:
    from .box_stats import default_recordings, format_box_stats, run_box_stats

    name, ds = args.dataset, get_sim_spec(args.dataset).sim
    if args.recordings < 1 or args.frames < 2:
        raise BimanualBenchError(f"--recordings {args.recordings} --frames {args.frames}: expected >= 1 and >= 2")
    start = time.perf_counter()
    result = run_box_stats(default_recordings(args.recordings), noise=ds.noise, frames=args.frames,
                           progress=not args.quiet)  # fmt: skip
    table, agree, total = format_box_stats(result)
    print(f"{name} (noise preset {ds.noise!r}): {args.recordings} rendered recordings, {args.frames} frames each; "
          "stage 2 on a perfect sensor and detector, the noise model with its chance terms off")  # fmt: skip
    print(table)
    print(f"\n{agree} of {total} statistics within 10 % of stage 2's ({time.perf_counter() - start:.0f} s)")
    return 0


def _list(args: argparse.Namespace) -> int:
    from tabulate import tabulate

    rows = [
        [i, len(SPECS[i].sim.keys), SPECS[i].sim.seed, SPECS[i].sim.noise, SPECS[i].description] for i in SIM_DATASETS
    ]
    print(tabulate(rows, headers=["id", "recordings", "seed", "noise", "description"]))
    return 0


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "sim",
        help="the simulated Bimanual Actions dataset",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="sim_command", metavar="SIM_COMMAND")
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])

    gen = sub.add_parser("generate", help="write a simulated dataset as a KIT folder")
    gen.add_argument("--out", required=True, help="output folder (created; must not exist or be empty)")
    gen.add_argument("--dataset", default=DEFAULT_DATASET, help="dataset id (default: %(default)s)")
    gen.add_argument("--seed", type=int, default=None, help="seed (default: the dataset's own)")
    gen.add_argument("--force", action="store_true", help="replace a non-empty output folder")
    gen.add_argument("--processes", type=int, default=None, help="worker processes (default: one per CPU core)")
    gen.add_argument("--quiet", action="store_true", help="no progress bar")
    gen.add_argument("--keys", nargs="+", metavar="KEY", default=None, help="only these recordings (a quick look)")
    gen.add_argument("--rgbd", action="store_true", help="also render RGB-D frames and the stage-1 files")
    gen.add_argument("--recordings", default=None, metavar="KEY,KEY,...", help="with --rgbd: render only these")
    gen.set_defaults(func=_generate)

    st = sub.add_parser("stats", help="label statistics beside the real figures")
    st.add_argument("--dataset", default=DEFAULT_DATASET, help="dataset id (default: %(default)s)")
    st.add_argument("--seed", type=int, default=None, help="seed (default: the dataset's own)")
    st.add_argument("--json", action="store_true", help="print the report as JSON")
    st.set_defaults(func=_stats)

    bs = sub.add_parser("box-stats", help="the noise model's boxes beside stage 2's on rendered frames, by state")
    bs.add_argument("--dataset", default=DEFAULT_DATASET, help="dataset id whose noise model (default: %(default)s)")
    bs.add_argument("--recordings", type=int, default=24, help="rendered recordings (default: %(default)s)")
    bs.add_argument("--frames", type=int, default=60, help="frames per recording (default: %(default)s)")
    bs.add_argument("--quiet", action="store_true", help="no progress bar")
    bs.set_defaults(func=_box_stats)

    ls = sub.add_parser("list", help="list the simulated dataset ids")
    ls.set_defaults(func=_list)
    return parser
