"""The ``rlseg`` command line: one module per command group (:mod:`.data`, :mod:`.train`,
:mod:`.models`, :mod:`.segment`, :mod:`.reproduce`) over the shared options of
:mod:`.common`; :func:`main` is the console script. Every error on bad input is one line
naming the input, and so is every warning the command's own process shows (``rlseg: warning:
...``; workers of ``--jobs N`` print Python's form); ``--debug`` shows the traceback and the
warnings' origins."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import warnings

from rlseg_core.cli import data, label, models, reproduce, segment, train
from rlseg_core.cli.common import make_parents
from rlseg_core.errors import RlsegError, did_you_mean, printable
from rlseg_core.version import __version__


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``rlseg`` sub-command."""
    parser = argparse.ArgumentParser(
        prog="rlseg",
        description="Semantic segmentation of indoor RGB-D images by combining "
        "per-category binary segmenters.",
    )
    parser.add_argument("--version", action="version", version=f"rlseg {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    parents = make_parents()
    for group in (data, label, train, models, segment, reproduce):
        group.add_commands(sub, parents)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``rlseg`` console script: without arguments, its help."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help()
        return 0
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    if not argv[0].startswith("-") and argv[0] not in commands.choices:
        hint = did_you_mean([argv[0]], commands.choices)
        print(
            f"rlseg: error: unknown command {printable(argv[0])!r}{hint}; known: "
            + ", ".join(commands.choices),
            file=sys.stderr,
        )
        return 2
    args = parser.parse_args(argv)
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C interrupts even where the shell ignored it
        signal.signal(signal.SIGINT, signal.default_int_handler)
    level = logging.INFO if args.verbose else logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        with warnings.catch_warnings():
            if not getattr(args, "debug", False):
                warnings.showwarning = show_warning
            return args.func(args)
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed pipe for exit
        return 0
    except KeyboardInterrupt:
        print(
            "rlseg: interrupted; finished outputs are kept, nothing half-written was left",
            file=sys.stderr,
        )
        return 130
    except Exception as exc:
        if getattr(args, "debug", False):
            raise
        message, code = describe_error(exc)
        print(f"rlseg: {printable(message)}", file=sys.stderr)
        return code


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Print a warning as one line, ``rlseg: warning: MESSAGE``, on a line of its own above any
    progress bar (the signature of :func:`warnings.showwarning`)."""
    from tqdm import tqdm  # imported when a warning is shown

    tqdm.write(f"rlseg: warning: {printable(message)}", file=file or sys.stderr)


def describe_error(exc: Exception) -> tuple[str, int]:
    """The one line shown for ``exc`` and the exit code: 2 for bad input, 1 for a bug."""
    if isinstance(exc, RlsegError):
        return f"error: {exc}", 2
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"error: {where}{exc.strerror or exc}", 2
    return (
        f"internal error: {type(exc).__name__}: {exc} (run again with --debug for the traceback)",
        1,
    )
