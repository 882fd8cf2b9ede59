"""A finished Snakemake run that exits at once, rather than a second later (the workflow calls this).

Snakemake's job rate limiter (``--max-jobs-per-timespan``, 100/1s by default since 9.0) starts a
``threading.Timer`` in every scheduling round, to wake the scheduler when the timespan is over. They
are not daemon threads, so a run that is over waits for the last of them before it exits: measured
with Snakemake 9.27, one job of the ICT workflow (``--forcerun evaluation``) took 3.0-3.7 s from the
command line, 1.9-2.5 s with these timers as daemon threads. A shorter timespan cannot be asked for
instead: the option takes whole units, and "250ms" reads as 250 minutes (its pattern tries "m" first).

The timers are made daemon threads, which the interpreter does not wait for at exit; while a run goes
on they wake the scheduler as before.
"""

from __future__ import annotations

import threading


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
