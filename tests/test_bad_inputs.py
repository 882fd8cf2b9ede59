"""Bad input met as a user meets it: one clear message naming the file, before heavy work, nothing lost."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from stages.mesh_io import read_mesh, write_mesh
from stages.synthetic_face import write_demo
from tests.meshes import quad_grid

ROOT = Path(__file__).resolve().parents[1]


def run(workdir: Path, captures: str = "in/captures", pair: str = "{capture: actor, target: broad}"):
    config = ["demo=false", f"captures_dir={captures}", "targets_dir=in/targets", "frames_per_job=2"]
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir)]
    command += ["--cores", "2", "--config", *config, f"pairs=[{pair}]"]
    return subprocess.run(command, capture_output=True, text=True)


def checksums(folder: Path) -> dict[str, str]:
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.mark.parametrize(
    "problem, message",
    [
        ("other-topology", "does not have the source neutral's topology"),
        ("other-units", "times the neutral's size"),
        ("garbage", "cannot be read as a mesh"),
    ],
)
def test_a_bad_frame_stops_the_run_before_heavy_work(tmp_path, problem, message):
    write_demo(tmp_path / "in", n_frames=4)
    frame = tmp_path / "in" / "captures" / "actor" / "frames" / "f0002.obj"
    if problem == "other-topology":
        write_mesh(quad_grid(), frame)
    elif problem == "other-units":
        mesh = read_mesh(frame)
        write_mesh(mesh.with_vertices(mesh.vertices * 10), frame)  # centimetres written as millimetres
    else:
        frame.write_bytes(b"\x00\xffnot a mesh" * 100)
    before = checksums(tmp_path / "in")
    result = run(tmp_path)
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert message in output and str(frame.name) in output
    results = tmp_path / "results" / "actor" / "broad"
    assert not (results / "mesh_image.exr").exists()  # stopped before the correspondence work
    assert not (results / "frames").exists()
    assert checksums(tmp_path / "in") == before  # inputs are only read


def test_spaces_non_ascii_names_and_stray_files_just_work(tmp_path):
    write_demo(tmp_path / "in", n_frames=2)
    captures = tmp_path / "in" / "my captures"
    (tmp_path / "in" / "captures").rename(captures)
    (captures / "actor").rename(captures / "acteur café")
    (captures / "acteur café" / "frames" / "notes.txt").write_text("taken on Tuesday")
    (captures / "acteur café" / "frames" / ".DS_Store").write_bytes(b"\x00\x01")
    result = run(tmp_path, captures="in/my captures", pair="{capture: acteur café, target: broad}")
    assert result.returncode == 0, result.stderr[-2000:]
    pair = tmp_path / "results" / "acteur café" / "broad"
    assert sorted(f.name for f in (pair / "frames").iterdir()) == ["f0000.obj", "f0001.obj"]
    assert (pair / "animation.usdc").is_file()
