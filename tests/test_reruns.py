"""Runs to trust: a run killed hard finishes on rerun, and agrees bit for bit with a clean run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from tests.workflow_runs import DEMO_CONFIG, N_FRAMES, write_demo_inputs

ROOT = Path(__file__).resolve().parents[1]


# A mesh pair and the photo pair of the finished run's three: a pair's files do not depend on the others.
PAIRS = ["actor/broad", "actor_photos/broad_photo"]


def command(workdir: Path) -> list[str]:
    """The finished run's command (conftest.py) for PAIRS, quiet."""
    snakefile = str(ROOT / "Snakefile")
    pairs = ", ".join("{{capture: {}, target: {}}}".format(*pair.split("/")) for pair in PAIRS)
    return [sys.executable, "-m", "snakemake", "-s", snakefile, "-d", str(workdir), "--cores", "2",
            "--quiet", "all", "--config", *DEMO_CONFIG, f"pairs=[{pairs}]"]  # fmt: skip


# What a capture's folder holds beside its pairs' folders, and a target's (results/targets/<target>/)
CAPTURE_OWN = {"checks", "cylindrical", "landmarks.json", "landmarks.png", "parts.json", "weights.json"}


def of_pairs(parts: tuple[str, ...]) -> bool:
    """Whether a path under results/ is PAIRS': in a pair's folder, or its capture's or target's own."""
    captures, targets = ({pair.split("/")[k] for pair in PAIRS} for k in (0, 1))
    if len(parts) < 2:
        return False
    if parts[0] == "targets":
        return parts[1] in targets
    return "/".join(parts[:2]) in PAIRS or (parts[0] in captures and parts[1] in CAPTURE_OWN)


def result_files(workdir: Path) -> dict[str, bytes]:
    """Every result file of PAIRS' captures and pairs but the logs and the solve times (and the tables
    over all pairs, which show them), as bytes: the EXRs too (no write time in their headers)."""
    files = {}
    for path in sorted((workdir / "results").rglob("*")):
        if (
            path.is_file()
            and of_pairs(path.relative_to(workdir / "results").parts)
            and "logs" not in path.parts
            and "timing" not in path.parts
        ):
            files[str(path.relative_to(workdir))] = path.read_bytes()
    return files


def test_a_run_killed_hard_finishes_on_rerun_and_matches_a_clean_run_bit_for_bit(finished_run, tmp_path):
    """A run killed hard mid-run and run again gives the same bytes in every result file as the
    session's clean run of the same inputs (conftest.py), pair by pair (a mesh pair and a photo pair):
    the rerun finishes the interrupted work, and every stage is deterministic (the two runs share no
    process; most of the killed run's files come from its rerun, the rest from before the kill). It
    stands for two clean runs compared, which cost a test of their own 95 s."""
    killed = tmp_path / "killed"
    write_demo_inputs(killed)
    # start, wait until a job has made its frames, then SIGKILL the whole process group mid-run
    process = subprocess.Popen(command(killed), start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    pair = killed / "results" / "actor" / "broad"
    while time.monotonic() < deadline and process.poll() is None:
        if len(list(pair.glob("chunks/*/*.obj"))) >= 2:  # a job's frames, before the pair's are gathered
            break
        time.sleep(0.2)
    assert process.poll() is None, "the run ended before it could be interrupted"
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()
    assert not (pair / "animation.usdc").exists()
    rerun = subprocess.run(command(killed), capture_output=True, text=True)  # the same command
    assert rerun.returncode == 0, rerun.stderr[-2000:]
    made, expected = result_files(killed), result_files(finished_run)
    assert made.keys() == expected.keys() and len(made) > 30
    assert [name for name in made if made[name] != expected[name]] == []
    # no temporary file is left behind by the interrupted writers
    assert not [p for p in (killed / "results").rglob(".*tmp*")]
    np.testing.assert_equal(len(list((pair / "frames").glob("*.obj"))), N_FRAMES)
