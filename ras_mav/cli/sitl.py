"""`ras-mav sitl ...`: the built-in SITL; its options belong to `python -m sim`."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    # main() hands `ras-mav sitl ...` straight to sim.cli.main, so this entry only lists it.
    p = sub.add_parser("sitl", help="run the built-in SITL vehicle (see `ras-mav sitl --help`)",
                       add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from sim.cli import main as sitl_main

    return sitl_main(args.rest)
