"""Shared fixtures: the real faces in ../shared/data, and the demo's finished run; and how the tests are
shared between pytest-xdist's workers (pyproject.toml's addopts: two, this machine's cores)."""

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


def pytest_collection_modifyitems(config, items):
    """Keep each costly shared fixture to one worker (``--dist loadgroup``): the tests that read the
    finished run go to one worker, as do the tests of one module that share a module's fixture (per
    parameter); every other test goes wherever a worker is free. Without groups each worker ran the
    finished run's workflow for itself (76 s of a 421 s suite)."""
    for item in items:
        if "finished_run" in item.fixturenames:
            group = "finished_run"
        else:
            shared = sorted(
                name
                for name, definitions in item._fixtureinfo.name2fixturedefs.items()
                if definitions[-1].scope == "module"
            )
            if not shared:
                continue
            params = getattr(item, "callspec", None)
            # no brackets: xdist takes a group name to end after the test id's last "]"
            group = item.module.__name__ + "".join(
                f":{params.params[name]}" if params and name in params.params else "" for name in shared
            )
        item.add_marker(pytest.mark.xdist_group(group))
