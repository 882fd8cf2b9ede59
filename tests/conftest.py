"""Shared fixtures: small meshes the tests make, and the real faces in ../shared/data."""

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
