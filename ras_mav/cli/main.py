"""`ras-mav SUBCOMMAND ...`: exit 0 success, 1 the spec or the flight failed, 2 bad input.

Each subcommand module has `add_parser(subparsers)` and `run(args) -> int`; errors of the
RasMavError family become one line on stderr and exit 2, never a traceback. Any other
exception is a bug: one line, a hint to report it, exit 1 (`--debug` prints the traceback).
Every subcommand takes `--debug` and `--max-input-mb` (the size limit of every input file).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from typing import NoReturn

from ras_mav import __version__, fileio
from ras_mav.cli._common import number
from ras_mav.errors import RasMavError

SUBCOMMANDS = ("plan", "verify", "compile", "sitl", "fly", "analyze", "replay", "relay",
               "campaign")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # argparse's usage errors: one line, exit 2
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ras-mav", description="Plan, fly and record reach-avoid-stay "
                     "missions over MAVLink.")
    parser.add_argument("--version", action="version", version=f"ras-mav {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)
    parser.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="print the traceback of an internal error")
    for name in SUBCOMMANDS:
        module = importlib.import_module(f"ras_mav.cli.{name}")
        module.add_parser(sub)
    for name, p in sub.choices.items():
        if name == "sitl":
            continue
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="print the traceback of an internal error")
        p.add_argument("--max-input-mb", type=number(0.001, 1e6, "MB"), default=None,
                       metavar="MB", help="size limit of every input file (defaults: mission "
                       "1, plan 16, log 32 MB)")
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "sitl":  # the SITL owns its own options (python -m sim)
        from sim.cli import main as sitl_main

        return sitl_main(argv[1:])
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, 2), --help or --version (0)
        return exc.code if isinstance(exc.code, int) else 2
    fileio.set_input_limit_mb(getattr(args, "max_input_mb", None))
    try:
        return int(args.run(args))
    except RasMavError as exc:
        print(f"ras-mav {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_status
    except BrokenPipeError:  # `ras-mav ... | head`: the reader left; say nothing more
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except OSError as exc:  # a path the user gave cannot be read or written
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"ras-mav {args.command}: error:{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"ras-mav {args.command}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"ras-mav {args.command}: error: out of memory (please report it with the "
              "command line and its input files)", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: say so in one line, never a bare traceback
        if getattr(args, "debug", False):
            traceback.print_exc()
        text = " ".join(str(exc).split())[:200]
        print(f"ras-mav {args.command}: internal error: {type(exc).__name__}: {text} (a bug: "
              "please report it with the command line and its input files; --debug shows the "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
