"""Runs to trust: two clean runs agree bit for bit; a run killed hard finishes on rerun, identically."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from stages.datasets.demo import write_demo

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ["inputs=folders", "captures_dir=in/captures", "targets_dir=in/targets", "frames_per_job=3"]


def command(workdir: Path) -> list[str]:
    snakefile = str(ROOT / "Snakefile")
    return [sys.executable, "-m", "snakemake", "-s", snakefile, "-d", str(workdir), "--cores", "2",
            "--quiet", "all", "--config", *CONFIG]  # fmt: skip


def make_inputs(workdir: Path, frames: int) -> None:
    write_demo(workdir / "in", n_frames=frames)


def result_files(workdir: Path) -> dict[str, bytes]:
    """Every result file but the logs and the solve times (and the tables that show them).

    EXR headers carry the write time (OpenImageIO's DateTime): their pixels are compared.
    """
    files = {}
    for path in sorted((workdir / "results").rglob("*")):
        timed = "timing" in path.parts or path.name in ("evaluation.md", "evaluation.html")
        if path.is_file() and "logs" not in path.parts and not timed:
            data = path.read_bytes()
            if path.suffix == ".exr":
                from stages.core.mesh_image_file import read_exr

                xyz, covered, _ = read_exr(path)
                data = xyz.tobytes() + covered.tobytes()
            files[str(path.relative_to(workdir))] = data
    return files


def test_two_clean_runs_give_identical_results(tmp_path):
    runs = []
    for name in ("first", "second"):
        workdir = tmp_path / name
        make_inputs(workdir, frames=6)
        subprocess.run(command(workdir), check=True, capture_output=True)
        runs.append(result_files(workdir))
    assert runs[0].keys() == runs[1].keys() and len(runs[0]) > 30
    different = [name for name in runs[0] if runs[0][name] != runs[1][name]]
    assert different == []


def test_a_run_killed_hard_finishes_on_rerun_and_matches_a_clean_run(tmp_path):
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    for workdir in (clean, killed):
        make_inputs(workdir, frames=24)
    subprocess.run(command(clean), check=True, capture_output=True)
    # start, wait until some frames exist, then SIGKILL the whole process group mid-run
    process = subprocess.Popen(command(killed), start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    frames = killed / "results" / "actor" / "broad" / "frames"
    while time.monotonic() < deadline and process.poll() is None:
        if frames.is_dir() and len(list(frames.glob("*.obj"))) >= 3:
            break
        time.sleep(0.2)
    assert process.poll() is None, "the run ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert not (killed / "results" / "actor" / "broad" / "animation.usdc").exists()
    rerun = subprocess.run(command(killed), capture_output=True, text=True)  # the same command
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    assert result_files(killed) == result_files(clean)
    # no temporary file is left behind by the interrupted writers
    assert not [p for p in (killed / "results").rglob(".*tmp*")]
    np.testing.assert_equal(len(list(frames.glob("*.obj"))), 24)
