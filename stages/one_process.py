"""Stages one after another in one Python process: a workflow job of several stages.

    python -m stages.one_process stages.retarget ARGS... --then stages.evaluation.metrics ARGS...

Each stage runs as ``python -m <stage> ARGS`` would (its own ``main``), in order; the first that
fails ends the job with its exit status. A 3D transfer job maps its frames and then scores them:
as two processes the scoring imported scipy, Open3D and pymeshlab again, about a second and a half
of each job's 8-9 s (25 ICT frames onto one target, measured twice each way); the results are
byte-identical. Between stages the process gives back what the last one freed (a garbage collection,
then glibc's ``malloc_trim``), so the job's peak memory is its largest stage's: on that job 330.0-332.8
MB in five runs, the mapping alone 330.2-332.6 MB in four, and 335.6-337.9 MB without giving back.
"""

from __future__ import annotations

import ctypes
import gc
import importlib
import sys
from collections.abc import Sequence

from stages.core.cli import exit_now

THEN = "--then"  # no stage takes an option of this name


def commands_of(argv: Sequence[str]) -> list[list[str]]:
    """``[stage, arguments...]`` per stage, from the words between ``--then``."""
    commands = [[]]
    for word in argv:
        if word == THEN:
            commands.append([])
        else:
            commands[-1].append(word)
    if any(not command or not command[0].startswith("stages.") for command in commands):
        usage = f"python -m stages.one_process stages.<stage> ARGS... [{THEN} stages.<stage> ARGS...]"
        raise SystemExit(f"usage: {usage}")
    return commands


def give_back_memory() -> None:
    """Return the freed heap to the system, where the C library can (glibc); elsewhere collect only."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    for stage, *arguments in commands_of(argv):
        status = importlib.import_module(stage).main(arguments)
        if status:
            return status
        give_back_memory()
    return 0


if __name__ == "__main__":
    exit_now(main())
