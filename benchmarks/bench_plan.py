"""How many jobs the workflow plans, and how long planning takes, as captures, frames and targets grow.

    python benchmarks/bench_plan.py [--captures 10] [--frames 300] [--targets 4] \\
        [--compare-with COMMIT] [--out FILE]

Writes the demo's capture ``--captures`` times with ``--frames`` frames each
(hard links of one demo capture's files) and its two mesh targets twice over
as ``--targets`` targets, then times ``snakemake -n`` from empty results
(pictures, metrics and all, as the defaults have them), the best of two, and
counts the planned jobs by rule. ``--compare-with``: the same plan with the
workflow of another commit (a ``git worktree`` of it), for a before/after in
one run.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.datasets.demo import write_demo  # noqa: E402


def write_inputs(folder: Path, captures: int, frames: int, targets: int) -> None:
    """``captures`` captures of ``frames`` frames and ``targets`` mesh targets, linked from one demo."""
    demo = folder / "demo"
    write_demo(demo, n_frames=frames)
    actor = demo / "captures" / "actor"
    for k in range(captures):
        capture = folder / "captures" / f"actor_{k:02d}"
        shutil.copytree(actor, capture, copy_function=os.link, ignore=shutil.ignore_patterns("shapes"))
    made = sorted((demo / "targets").iterdir())
    for k in range(targets):
        shutil.copytree(made[k % len(made)], folder / "targets" / f"{made[k % len(made)].name}_{k}",
                        copy_function=os.link)  # fmt: skip


def plan(root: Path, workdir: Path, inputs: Path) -> tuple[float, dict[str, int]]:
    """(seconds, jobs per rule) of ``snakemake -n`` with the Snakefile under ``root``, best of two."""
    command = [sys.executable, "-m", "snakemake", "-s", str(root / "Snakefile"), "-d", str(workdir),
               "--cores", "2", "-n", "--config", "inputs=folders", f"captures_dir={inputs / 'captures'}",
               f"targets_dir={inputs / 'targets'}"]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(root))  # the stages of that checkout
    best, counts = float("inf"), {}
    for _ in range(2):
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, env=env)
        best = min(best, time.perf_counter() - start)
        if done.returncode:
            raise SystemExit(f"snakemake -n failed:\n{done.stderr[-3000:]}")
        table = (done.stdout + done.stderr).split("Job stats:")[1]
        counts = {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.MULTILINE)}
    return best, counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--captures", type=int, default=10)
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--targets", type=int, default=4)
    parser.add_argument("--compare-with", help="a commit whose workflow is planned beside this one's")
    add_out_argument(parser, "bench_plan")
    args = parser.parse_args()
    figures = Figures("bench_plan")
    results = args.captures * args.frames * args.targets
    rows = figures.table(
        "plan",
        f"`snakemake -n` over {args.captures} captures of {args.frames} frames onto {args.targets} targets "
        f"({results} frame results), from empty results, best of two",
        ["workflow", "jobs", "jobs per frame result", "seconds", "largest rules (jobs)"],
    )
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        write_inputs(scratch / "in", args.captures, args.frames, args.targets)
        roots = {"this checkout": ROOT}
        if args.compare_with:
            worktree = scratch / "old"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(worktree),
                            args.compare_with], check=True, capture_output=True)  # fmt: skip
            roots[args.compare_with] = worktree
        try:
            for label, root in roots.items():
                seconds, counts = plan(root, scratch / f"work_{len(rows)}", scratch / "in")
                total = counts.pop("total")
                largest = ", ".join(f"{r} {n}" for r, n in sorted(counts.items(), key=lambda x: -x[1])[:4])
                rows.append([label, total, round(total / results, 4), round(seconds, 1), largest])
                print(label, total, "jobs", round(seconds, 1), "s;", largest)
        finally:
            if args.compare_with:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(worktree)],
                               capture_output=True)  # fmt: skip
    figures.write(args.out)


if __name__ == "__main__":
    main()
