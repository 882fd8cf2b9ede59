"""Gather a pair's result frames from its jobs' folders into one folder, where users find them.

Each frame's job writes it into its own folder (chunks/<chunk>/: a Snakemake
rule's outputs cannot depend on how many frames a job has). This stage puts
every file of those folders into the results' frames/ folder as a hard link, so
that 300 frames take no more room than one copy, or as a copy where the two lie
on different file systems. One job per pair: a Snakemake job per frame made
12,000 jobs of 10 captures of 300 frames onto 4 targets. Files keep their
names, and two jobs never make the same name (a frame belongs to one chunk);
the folder is made anew, so a frame taken out of the capture leaves with it.

    python -m stages.collect_frames --out results/<capture>/<target>/frames JOB_FOLDER [JOB_FOLDER ...]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from stages.core.cli import exit_now, run_stage


def collect_frames(job_folders: list[Path], out: Path) -> int:
    """Link (else copy) every file of ``job_folders`` into ``out``, made anew; how many files."""
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    count = 0
    for folder in job_folders:
        for made in sorted(folder.iterdir()):
            if not made.is_file() or made.name.startswith("."):  # Snakemake's .snakemake_timestamp
                continue
            target = out / made.name
            if target.exists():
                raise ValueError(f"{made}: another job already made {made.name}")
            try:
                os.link(made, target)
            except OSError:  # another file system, or one without hard links
                shutil.copy2(made, target)
            count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.collect_frames", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", required=True, type=Path, help="the frames' folder (made anew)")
    parser.add_argument("jobs", nargs="+", type=Path, help="the jobs' folders, each holding its frames")

    def work(args: argparse.Namespace) -> None:
        count = collect_frames(args.jobs, args.out)
        print(f"collect_frames: {count} files from {len(args.jobs)} jobs into {args.out}", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(ValueError, FileNotFoundError))


if __name__ == "__main__":
    exit_now(main())
