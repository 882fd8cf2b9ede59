"""Stages one after another in one Python process: a workflow job of several stages.

    python -m stages.one_process stages.retarget ARGS... --then stages.evaluation.metrics ARGS...

Each stage runs as ``python -m <stage> ARGS`` would (its own ``main``), in order; the first that
fails ends the job with its exit status. A 3D transfer job maps its frames and then scores them:
as two processes the scoring imported scipy, Open3D and pymeshlab again, about a second and a half
of each job's 8-9 s (25 ICT frames onto one target, measured twice each way); the results are
byte-identical.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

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


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    for stage, *arguments in commands_of(argv):
        status = importlib.import_module(stage).main(arguments)
        if status:
            return status
    return 0


if __name__ == "__main__":
    sys.exit(main())
