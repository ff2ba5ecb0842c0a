"""The ``ratsim`` command: argument parsing only; each subcommand lives in its own module.

Each module in ``SUBCOMMANDS`` defines ``add_parser(subparsers)`` (which must call
``parser.set_defaults(run=run)``) and ``run(args) -> int``. Known errors (any
:class:`ratslam.errors.RatsimError`) become one line on stderr and exit code 1.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from ratslam.errors import RatsimError

SUBCOMMANDS = ("record", "slam", "list", "run", "compare")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ratsim",
        description="Simulation-driven evaluation of bio-inspired robot navigation.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"benchmarks.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"benchmarks.cli.{name}":
                continue  # subcommand not built yet
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except RatsimError as exc:
        print(f"ratsim {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"ratsim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
