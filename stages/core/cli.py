"""One command line for every stage: parse the arguments, do the work, report an input error.

An error the user can fix (a broken mesh, a landmark file in the wrong units, a
photo without a face) is one line on stderr, ``error: <file>: <what to do>``,
and exit status 2, which Snakemake shows with the job's log; anything else is
a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import atexit
import os
import sys
import threading
from collections.abc import Callable, Sequence


def run_stage(
    parser: argparse.ArgumentParser,
    argv: Sequence[str] | None,
    work: Callable[[argparse.Namespace], None],
    errors: tuple[type[Exception], ...],
) -> int:
    """Exit status of ``work(parsed arguments)``: 0, or 2 after printing an error of the ``errors`` kinds."""
    args = parser.parse_args(argv)
    try:
        work(args)
    except errors as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    return 0


def exit_now(status: int) -> None:
    """End a stage's process with ``status``: its exit handlers run and its output is flushed, but the
    interpreter is not torn down (every module's objects freed, the native libraries' destructors run):
    a transfer job of the ICT workflow lived 0.41-0.45 s after its ``main`` ended, 0.23-0.25 s without
    the teardown (measured twice each way).
    Where a thread of its own still runs, the process exits as ``sys.exit`` would, waiting for it."""
    main = threading.main_thread()
    if any(t is not main and not t.daemon and t.is_alive() for t in threading.enumerate()):
        sys.exit(status)
    atexit._run_exitfuncs()
    end_process(status)


def end_process(status: int) -> None:
    """Flush standard output and error, and end the process at once with ``status``."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed or gone: nothing left to write
            pass
    os._exit(status)
