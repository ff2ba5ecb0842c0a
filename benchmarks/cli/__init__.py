"""The ``ratsim`` command: argument parsing only; each subcommand lives in its own module.

Each module in ``SUBCOMMANDS`` defines ``add_parser(subparsers)`` (which must call
``parser.set_defaults(run=run)``) and ``run(args) -> int``. Known errors (any
:class:`ratslam.errors.RatsimError`) become one line on stderr and exit code 1; a reader
that closes the pipe early ends the command quietly (exit code 141, as for shell tools).
SIGTERM (what ``timeout``, containers and schedulers send) is treated like Ctrl-C: the work
in progress is cleaned up (partial logs, scratch folders), a message is printed and the
exit code is 143 (130 for Ctrl-C).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading

from ratslam.errors import RatsimError

SUBCOMMANDS = ("record", "slam", "list", "run", "compare", "trace", "video", "floor")


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: unwinds like Ctrl-C, so ``with`` blocks and ``finally`` clean up."""


class _SigtermHandler:
    """Raises :class:`Terminated` on the first SIGTERM and remembers that one came.

    The memory matters because the signal can land inside a library call (GL context
    creation, a file write) whose own error handling turns the interruption into an error of
    its own, or a clean-up step can fail on the half-finished state; either would replace
    ``Terminated`` on its way up. The command was still ended by SIGTERM, and says so.
    """

    def __init__(self) -> None:
        self.received = False

    def __call__(self, signum, frame) -> None:
        self.received = True
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # one is enough: let the clean-up finish
        raise Terminated()


def _version() -> str:
    """The installed ratsim distribution's version."""
    import importlib.metadata

    try:
        return importlib.metadata.version("ratsim")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ratsim",
        description="Simulation-driven evaluation of bio-inspired robot navigation.",
    )
    parser.add_argument("--version", action="version", version=f"ratsim {_version()}")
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


def _single_threaded_blas() -> None:
    """Default BLAS to one thread (the user's setting wins).

    The per-frame paths are small matrix products; OpenBLAS's spinning worker threads
    stalled them for seconds on a busy 2-core machine. Parallelism comes from the
    episode executors instead. Must run before numpy is first imported; spawned
    workers inherit it.
    """
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def main(argv: list[str] | None = None) -> int:
    _single_threaded_blas()
    parser = build_parser()
    args = parser.parse_args(argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    sigterm = _SigtermHandler()
    previous = signal.signal(signal.SIGTERM, sigterm) if in_main_thread else None
    try:
        return _dispatch(args, sigterm)
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _dispatch(args: argparse.Namespace, sigterm: _SigtermHandler | None = None) -> int:
    """Run the subcommand; known errors and interruptions become one line and an exit code."""
    try:
        code = int(args.run(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        # the reader went away (``ratsim trace RUN | head``): normal for a Unix filter.
        # Point stdout at devnull so the interpreter's final flush cannot raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE, what a shell tool killed by the pipe returns
    except Terminated:
        print(f"ratsim {args.command}: terminated (SIGTERM); unfinished work was removed", file=sys.stderr)
        return 143  # 128 + SIGTERM
    except KeyboardInterrupt:
        print(f"ratsim {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if sigterm is not None and sigterm.received:
            # SIGTERM came first; what surfaced is its consequence (see _SigtermHandler)
            print(f"ratsim {args.command}: terminated (SIGTERM); unfinished work was removed "
                  f"(the interrupted step ended with {type(exc).__name__}: {exc})", file=sys.stderr)
            return 143
        if isinstance(exc, RatsimError):
            print(f"ratsim {args.command}: error: {exc}", file=sys.stderr)
            return 1
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
