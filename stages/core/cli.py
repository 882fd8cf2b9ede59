"""One command line for every stage: parse the arguments, do the work, report an input error.

An error the user can fix (a broken mesh, a landmark file in the wrong units, a
photo without a face) is one line on stderr, ``error: <file>: <what to do>``,
and exit status 2, which Snakemake shows with the job's log; anything else is
a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys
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
