"""Running the workflow as a user does, from the tests: the Snakefile of this checkout, two cores."""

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
