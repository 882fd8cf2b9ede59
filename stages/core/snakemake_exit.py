"""A finished Snakemake run that exits at once, rather than a second later (the workflow calls this).

Snakemake's job rate limiter (``--max-jobs-per-timespan``, 100/1s by default since 9.0) starts a
``threading.Timer`` in every scheduling round, to wake the scheduler when the timespan is over. They
are not daemon threads, so a run that is over waits for the last of them before it exits: measured
with Snakemake 9.27, one job of the ICT workflow (``--forcerun evaluation``) took 3.0-3.7 s from the
command line, 1.9-2.5 s with these timers as daemon threads. A shorter timespan cannot be asked for
instead: the option takes whole units, and "250ms" reads as 250 minutes (its pattern tries "m" first).

The timers are made daemon threads, which the interpreter does not wait for at exit; while a run goes
on they wake the scheduler as before.

Then the interpreter's teardown: freeing every object of some 1,700 modules took a Snakemake of the
ICT workflow 0.3-0.8 s after its run was over, as much as a fifth of a no-op rerun. The exit handlers
run (Snakemake's temporary folders removed, its log closed), then the process ends with the status
Snakemake gave ``sys.exit`` (:func:`exit_without_teardown`), as the stages do (``core.cli.exit_now``).
"""

from __future__ import annotations

import atexit
import sys
import threading

from stages.core.cli import end_process


def reevaluate_after(scheduler, delay: float) -> None:
    """Snakemake's ``JobScheduler._schedule_reevalutation``, with a daemon timer."""
    timer = threading.Timer(delay, scheduler._open_jobs.release)
    timer.daemon = True
    timer.start()


def exit_without_waiting_for_timers() -> bool:
    """Put :func:`reevaluate_after` in place of Snakemake's own; False where this Snakemake has no
    such method (its runs then wait for their timers, as before)."""
    try:
        from snakemake.scheduling.job_scheduler import JobScheduler
    except ImportError:
        return False
    if not callable(getattr(JobScheduler, "_schedule_reevalutation", None)):
        return False
    JobScheduler._schedule_reevalutation = reevaluate_after
    return True


_ENDING: list = []  # the handler below, once per process however often the workflow is read


def exit_without_teardown() -> None:
    """At exit, run the exit handlers, then end the process with the status Snakemake passed to
    ``sys.exit``, skipping the interpreter's teardown; a process that ends otherwise (an uncaught
    exception) is torn down as before."""
    if _ENDING:
        return
    statuses = []
    system_exit, excepthook = sys.exit, sys.excepthook

    def recording_exit(status=None):
        statuses.append(status)
        system_exit(status)

    def uncaught(*exception):
        statuses.clear()  # the process ends in this exception, not with a status given before it
        excepthook(*exception)

    def end() -> None:
        atexit.unregister(end)
        if not statuses:
            return
        status = statuses[-1]
        # as the interpreter reads it: None is success, a message (printed already) is failure
        code = 0 if status is None else status if isinstance(status, int) else 1
        atexit._run_exitfuncs()  # the handlers registered before this one, which would run after it
        end_process(code)

    sys.exit, sys.excepthook = recording_exit, uncaught
    atexit.register(end)
    _ENDING.append(end)
