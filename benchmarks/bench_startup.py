"""Start-up: what a job pays before its work, per stage, beside Python's own start.

    python benchmarks/bench_startup.py [--rounds 5] [--out FILE]

Each stage a rule runs (``stages/<stage>.py``, and the evaluation's metrics,
pictures and table) started as ``python -m stages.<stage> --help``, the best
of ``--rounds`` runs, beside ``python -c pass``; then the libraries the
stages import where they use them, each alone (``import X``), and Open3D as
the stages import it (``stages.core.open3d_lite``, without its web
visualizer) beside a plain ``import open3d``. Best of rounds, since this
machine is shared and noisy; issue #31's goal is a start-up of at most 0.35 s
for a stage that neither renders nor reads that format.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402

EVALUATION = ("stages.evaluation.metrics", "stages.evaluation.pictures", "stages.evaluation.table")
LIBRARIES = {  # what the stages import where they use it
    "numpy": "import numpy",
    "scipy.sparse": "import scipy.sparse",
    "scipy.spatial": "import scipy.spatial",
    "pymeshlab": "import pymeshlab",
    "cv2": "import cv2",
    "OpenImageIO": "import OpenImageIO",
    "pxr (Usd)": "from pxr import Usd",
    "open3d": "import open3d",
    "open3d, as the stages import it": "from stages.core.open3d_lite import o3d",
}


def best_seconds(command: list[str], rounds: int) -> float:
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        subprocess.run(command, cwd=ROOT, check=True, capture_output=True)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    add_out_argument(parser, "bench_startup")
    args = parser.parse_args()
    figures = Figures("bench_startup")
    python = best_seconds([sys.executable, "-c", "pass"], args.rounds)
    figures.number("python -c pass (s)", round(python, 3))
    stages = sorted(
        f"stages.{p.stem}" for p in (ROOT / "stages").glob("*.py") if p.stem not in ("__init__", "chain")
    )
    table = figures.table(
        "stages",
        f"Start-up of each stage, `python -m <stage> --help`, best of {args.rounds} (s)",
        ["stage", "seconds", "over python -c pass"],
    )
    for module in [*stages, *EVALUATION]:
        seconds = best_seconds([sys.executable, "-m", module, "--help"], args.rounds)
        table.append([module, round(seconds, 3), round(seconds - python, 3)])
        print(f"{module:32s} {seconds:.3f} s", file=sys.stderr)
    libraries = figures.table(
        "libraries",
        f"Each library the stages use, imported alone, best of {args.rounds} (s, over python -c pass)",
        ["library", "seconds"],
    )
    for name, statement in LIBRARIES.items():
        seconds = best_seconds([sys.executable, "-c", statement], args.rounds)
        libraries.append([name, round(seconds - python, 3)])
        print(f"{name:32s} {seconds - python:.3f} s", file=sys.stderr)
    figures.write(args.out)


if __name__ == "__main__":
    main()
