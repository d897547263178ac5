"""`ras-mav campaign SPEC.toml --out DIR`: many plans or flights, on local cores or on Dask.

Exit 0 every case ran and none failed (infeasible and invalid starts are outcomes, not
failures), 1 some case failed, 2 bad input (spec, arguments, unreachable scheduler), 130
interrupted (what was done is saved; --resume runs the rest).
`ras-mav campaign --report DIR` redraws DIR/report.html from DIR's results.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ras_mav.cli._common import print_json
from ras_mav.errors import UsageError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="run a campaign of plans or flights (local pool or "
                       "Dask) into DIR/results.parquet and DIR/report.html",
                       description="Expand a campaign spec into cases (mission, planner, "
                       "start, air level, seed, fault), run each on a worker process of the "
                       "local pool (default) or on a Dask cluster, and write one row per case "
                       "to DIR/results.parquet and a report to DIR/report.html.")
    p.add_argument("spec", nargs="?", help="campaign spec (TOML), e.g. "
                   "missions/campaigns/paper-grid.toml")
    p.add_argument("--out", metavar="DIR", help="campaign folder (results, logs, report)")
    p.add_argument("--workers", type=int, metavar="N",
                   help=f"local worker processes (default: the cores, {os.cpu_count()})")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask distributed scheduler instead (ras-mav[cluster])")
    p.add_argument("--no-pin", dest="pin", action="store_false",
                   help="do not pin each local worker to a core of its own (lockstep flights "
                   "are pinned when there are as many cores as workers)")
    p.add_argument("--resume", action="store_true",
                   help="run only the cases DIR does not hold yet")
    p.add_argument("--keep-logs", choices=["all", "failed", "none"], default="failed",
                   help="fly mode: which flight logs stay under DIR/logs (default failed)")
    p.add_argument("--report", metavar="DIR", dest="report_dir",
                   help="only redraw DIR/report.html from DIR's results")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ras_mav.campaign.report import write_report

    if args.report_dir is not None:
        if args.spec is not None:
            raise UsageError("--report", "a campaign folder alone (no SPEC)", args.spec)
        path = write_report(Path(args.report_dir))
        print(f"campaign: wrote {path}")
        return 0
    if args.spec is None:
        raise UsageError("SPEC", "a campaign spec (or --report DIR)", "nothing")
    if not args.out:
        raise UsageError("--out", "a folder for the campaign's results", "nothing")
    if args.workers is not None and args.workers < 1:
        raise UsageError("--workers", "a number of processes >= 1", args.workers)
    if args.scheduler is not None:
        from ras_mav.campaign.dask_backend import probe

        probe(args.scheduler)
    from ras_mav.campaign.run import run_campaign
    from ras_mav.campaign.spec import load_spec

    out = Path(args.out).resolve()
    backend = _backend(args, out)  # first: an unreachable scheduler is said at once
    spec = load_spec(args.spec)
    for note in spec.notes:
        print(f"campaign: note: {note}", file=sys.stderr)
    summary = run_campaign(spec, out, backend, resume=args.resume, keep_logs=args.keep_logs)
    report = write_report(out)
    if args.json:
        print_json({**summary.to_dict(), "report": str(report)})
    else:
        st = ", ".join(f"{k} {v}" for k, v in summary.statuses.items()) or "nothing to run"
        print(f"campaign {summary.name} ({summary.mode}): {summary.ran} cases run in "
              f"{summary.wall_s:.1f} s ({summary.skipped} already done): {st}; "
              f"{summary.passed} passed, {summary.failures} failed")
        print(f"  results {out / 'results.parquet'}, report {report}")
    if summary.interrupted:
        print("campaign: interrupted; what was done is saved (--resume runs the rest)",
              file=sys.stderr)
        return 130
    return 1 if summary.failures else 0


def _backend(args: argparse.Namespace, out: Path):
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError("--workers", "no --workers with --scheduler (the cluster has its "
                             "own)", args.workers)
        from ras_mav.campaign.dask_backend import DaskBackend

        return DaskBackend(args.scheduler, str(out))
    from ras_mav.campaign.flycase import reap
    from ras_mav.campaign.pool import LocalPool

    return LocalPool(args.workers or os.cpu_count() or 1, str(out),
                     on_death=lambda case: reap(out, case), pin=args.pin)
