"""`ras-mav analyze FLIGHT.mcap`: did the flight meet its spec, and if not, when and why.

Thin: argument parsing and file placement only; the work is in ras_mav.analyze (pyulog's
lesson: every CLI a few lines over a library call).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ras_mav.analyze import export, report
from ras_mav.analyze.salvage import salvage
from ras_mav.cli._common import number, print_json
from ras_mav.fileio import check_output, check_output_dir, write_atomic
from ras_mav.record import open_flight


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze", help="check a flight log against its spec; report, exports, salvage",
        description="Check the flown track of an MCAP flight log against the mission's spec "
        "(first violation, clearance per box), measure tracking, the setpoint stream and the "
        "link, and print a Markdown summary. Exit 0 the spec held, 1 it did not, 2 the file "
        "is unusable; a log of a flight that never happened: \"not flown: <reason>\", exit 1.")
    p.add_argument("log", help="flight log (.mcap) written by ras-mav fly or replay")
    p.add_argument("--report", metavar="OUT.html", help="write a self-contained HTML report")
    p.add_argument("--csv", metavar="DIR", help="write one CSV per topic and merged.csv")
    p.add_argument("--rate", type=number(0.01, 1000, "Hz"), default=20.0, metavar="HZ",
                   help="clock of merged.csv (default 20 Hz)")
    p.add_argument("--tlog", metavar="OUT.tlog", help="export every frame as a QGC .tlog")
    p.add_argument("--figures", metavar="DIR", help="write the report's figures as PNG files")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--baseline", metavar="OTHER.mcap",
                   help="compare the metrics and overlay the flown path of another log")
    p.add_argument("--salvage", metavar="OUT.mcap",
                   help="write the recoverable part of a damaged log as a complete file")
    p.add_argument("--threshold", type=number(1e-6, 1000, "m"),
                   default=report.metrics.TRACK_THRESHOLD_M,
                   metavar="M", help="tracking error threshold, m (default 0.1)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    for option, path in (("--report", args.report), ("--tlog", args.tlog),
                         ("--salvage", args.salvage)):
        if path:
            check_output(path, option)
    for option, path in (("--csv", args.csv), ("--figures", args.figures)):
        if path:
            check_output_dir(path, option)
    from ras_mav.analyze import html  # matplotlib: only when a figure is drawn

    log = open_flight(args.log)
    if args.salvage:
        print(salvage(args.log, args.salvage).line(args.salvage), file=sys.stderr)
    try:
        rep = report.analyze(log, args.threshold)
    except report.NotFlown as exc:
        if args.json:
            print_json({"log": args.log, "ok": False, "flown": False, "reason": str(exc)})
        else:
            print(f"not flown: {exc}")
        return 1
    base = comparison = None
    if args.baseline:
        base = report.analyze(open_flight(args.baseline), args.threshold)
        comparison = report.compare(rep, base)
    if args.report:
        html.write_html(args.report, rep, base, comparison)
    if args.figures:
        out = Path(args.figures)
        out.mkdir(parents=True, exist_ok=True)
        for name, png in html.figures(rep, base).items():
            write_atomic(out / f"{name}.png", png, "--figures")
        print(f"analyze: figures in {out}", file=sys.stderr)
    if args.csv:
        files = export.write_csv_dir(rep, args.csv, args.rate)
        print(f"analyze: {len(files)} CSV files in {args.csv}", file=sys.stderr)
    if args.tlog:
        n = export.write_tlog(log, args.tlog)
        print(f"analyze: {args.tlog}: {n} frames", file=sys.stderr)
    if args.json:
        doc = rep.to_dict()
        if comparison is not None:
            doc["baseline"] = {"log": args.baseline, "metrics": comparison}
        print_json(doc)
    else:
        sys.stdout.write(report.markdown(rep, comparison))
    return 0 if rep.ok else 1
