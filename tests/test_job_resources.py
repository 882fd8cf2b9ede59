"""What the frame jobs ask a cluster scheduler for: sizes from headers; at least what was measured."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stages.core import job_resources
from stages.core.image_io import write_image
from stages.core.mesh_io import MeshWriter, write_mesh
from stages.datasets.demo import write_demo_photos
from tests.meshes import quad_grid

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off"])
def test_vertex_counts_come_from_the_files_headers_or_vertex_lines(tmp_path, suffix):
    mesh = quad_grid(30, 20)
    write_mesh(mesh, tmp_path / f"m{suffix}")
    assert job_resources.mesh_vertex_count(tmp_path / f"m{suffix}") == mesh.n_vertices


def test_photo_size_comes_from_the_header(tmp_path):
    write_image(tmp_path / "p.png", np.zeros((120, 90, 3), np.float32))
    assert job_resources.photo_pixels(tmp_path / "p.png") == 120 * 90


def test_requests_cover_what_the_jobs_were_measured_to_use(tmp_path):
    """Peak memory and time measured on this machine (see the module docstring)."""
    for side, measured_mb, measured_s in ((1350, 1440, 7.0), (2700, 4850, 58.0)):
        photo = tmp_path / f"photo_{side}.png"
        write_image(photo, np.zeros((side, side, 3), np.float32))
        request = job_resources.photo_job(photo, photo, frames=25)
        assert request["mem_mb"] >= measured_mb
        assert request["runtime"] * 60 >= 25 * measured_s
    small = tmp_path / "small.png"
    write_image(small, np.zeros((320, 320, 3), np.float32))
    assert job_resources.photo_job(small, small, 4) == {"mem_mb": 750, "runtime": 30}
    # ICT's face region onto a remeshed target, 8 frames: 337 MB; a 100k-vertex mesh, 300 frames: 1.32 GB
    big = quad_grid(316, 316)
    MeshWriter(big, ".ply").write(big.vertices, tmp_path / "big.ply")
    assert job_resources.mesh_job(tmp_path / "big.ply", tmp_path / "big.ply", 300)["mem_mb"] >= 1320
    assert job_resources.mesh_job(tmp_path / "big.ply", tmp_path / "big.ply", 1)["mem_mb"] < 1320


def test_the_workflow_asks_for_a_large_photos_memory(tmp_path):
    write_demo_photos(tmp_path / "in" / "captures", tmp_path / "in" / "targets", n_frames=2)
    target = next((tmp_path / "in" / "targets").glob("*/neutral.png"))
    write_image(target, np.zeros((2000, 2000, 3), np.float32))  # a dry run reads only its header
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path), "-n"]
    command += ["--cores", "2", "--config", "inputs=folders", "captures_dir=in/captures"]
    command += ["targets_dir=in/targets"]
    run = subprocess.run(command, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    jobs = re.findall(r"rule analogy2d:.*?resources: [^\n]*mem_mb=(\d+)", run.stdout + run.stderr, re.S)
    capture = next((tmp_path / "in" / "captures").iterdir()) / "neutral.png"
    expected = job_resources.photo_job(capture, target, 2)["mem_mb"]
    assert jobs and all(int(mb) == expected for mb in jobs) and expected > 2000
