"""Shared fixtures: the real faces in ../shared/data, and the demo's finished run."""

from __future__ import annotations

from pathlib import Path

import pytest

from stages.datasets.ict_facekit import ICTFaceKit

ROOT = Path(__file__).resolve().parents[1]
ICT_DIR = ROOT.parent / "shared" / "data" / "ict-facekit"


@pytest.fixture(scope="session")
def ict() -> ICTFaceKit:
    if not (ICT_DIR / "FaceXModel" / "generic_neutral_mesh.obj").is_file():
        pytest.skip(f"ICT FaceKit data not found at {ICT_DIR} (see ../shared/data/README.md)")
    return ICTFaceKit(ICT_DIR)


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory) -> Path:
    """The demo's whole workflow, run once for the session (some 100 s): test_workflow reads its results
    and plans edits on it (restoring every input it edits), test_reruns compares a killed run with it."""
    from tests.workflow_runs import DEMO_CONFIG, snakemake, write_demo_inputs

    workdir = tmp_path_factory.mktemp("workflow")
    write_demo_inputs(workdir)
    run = snakemake(workdir, config=DEMO_CONFIG)
    assert run.returncode == 0, run.stderr[-3000:]
    (workdir / "run.log").write_text(run.stdout)  # what the run said at its end (onsuccess)
    return workdir
