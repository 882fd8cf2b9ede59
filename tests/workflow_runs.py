"""Running the workflow as a user does, from the tests: the Snakefile of this checkout, two cores; and
the demo's finished run that several test modules read (conftest.py's ``finished_run``)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def snakemake(workdir: Path, *args: str, config: list[str]) -> subprocess.CompletedProcess:
    """``snakemake -s Snakefile -d workdir --cores 2 [args] --config [config]``, its output captured."""
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir)]
    command += ["--cores", "2", *args]
    if config:
        command += ["--config", *config]
    return subprocess.run(command, capture_output=True, text=True)


N_FRAMES, FRAMES_PER_JOB = 6, 2  # the finished run's frames (mesh capture) and frames per job
DEMO_CONFIG = [
    "inputs=folders",
    "captures_dir=in/captures",
    "targets_dir=in/targets",
    f"frames_per_job={FRAMES_PER_JOB}",
]


def write_demo_inputs(workdir: Path) -> None:
    """The finished run's inputs under ``workdir/in``: the synthetic demo's meshes, shapes and photos."""
    from stages.datasets.demo import write_demo, write_demo_photos

    write_demo(workdir / "in", n_frames=N_FRAMES)
    write_demo_photos(workdir / "in" / "captures", workdir / "in" / "targets", n_frames=3)
