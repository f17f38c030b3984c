"""`contour-teach study`: sweep SDD and DX on a part and print the tracking error of each pair."""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from app.cli.teach import add_run_arguments, prepare_run
from sim.config import ConfigError


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give numbers separated by commas, e.g. 1,2,3") from None
    if not values:
        raise argparse.ArgumentTypeError("give at least one number")
    return values


def add_study_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "study", help="sweep SDD and DX on a part: the tracking error of each pair (mm, mm^2)",
        description="Teach once per (SDD, DX) pair and print n, mean of e^2 (Eq. 15), std (Eq. 16) and moves. "
                    "All other options are those of `teach`.")
    add_run_arguments(p)  # the part, path, preset, algorithm and seed, as for `teach`
    p.add_argument("--csv", type=Path, help="write one row per (SDD, DX) here")
    p.add_argument("--sdd-mm", dest="sdd_list", type=_floats, default=[1.0, 2.0, 2.21, 3.0, 4.0, 5.0],
                   help="SDD values [mm], comma-separated (default 1,2,2.21,3,4,5)")
    p.add_argument("--dx-mm", dest="dx_list", type=_floats, default=[5.0, 10.0, 20.0],
                   help="DX values [mm], comma-separated (default 5,10,20)")
    # config_from_args reads one SDD and DX: the sweep replaces them run by run.
    p.set_defaults(func=run_study, sdd_mm=2.21, dx_mm=10.0)


def run_study(args: argparse.Namespace) -> int:
    from sim.study import best, sweep

    prepared = prepare_run(args, "study")
    if prepared is None:
        return 2
    base, workpiece = prepared
    print(f"{'SDD [mm]':>9s} {'DX [mm]':>8s} {'SDD/DX':>7s} {'n':>4s} {'mean e^2 [mm^2]':>16s} {'std [mm]':>9s} "
          f"{'moves':>6s}  fault")

    def show(r):
        print(f"{r['sdd_mm']:9.2f} {r['dx_mm']:8.2f} {r['sensitivity']:7.3f} {r['n']:4d} {r['mse_mm2']:16.3f} "
              f"{r['std_mm']:9.3f} {r['moves']:6d}  {r['fault'] or ''}", flush=True)

    try:
        rows = sweep(base, args.sdd_list, args.dx_list, workpiece=workpiece, on_result=show)
    except ConfigError as e:
        print(f"contour-teach study: error: {e}", file=sys.stderr)
        return 2
    top = best(rows)
    if top:
        print(f"best: SDD {top['sdd_mm']:g} mm, DX {top['dx_mm']:g} mm -> {top['mse_mm2']:.3f} mm^2 "
              f"({top['n']} knots)")
    if args.csv is not None:
        with Path(args.csv).open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0
