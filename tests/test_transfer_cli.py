"""The same-topology transfer stage from its command line, as a user runs it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stages import transfer as transfer_stage
from stages.core.mesh_io import read_mesh, write_mesh
from stages.core.similarity import apply_transform
from tests.meshes import expression, quad_grid, random_rigid

ROOT = Path(__file__).resolve().parents[1]


def make_inputs(tmp_path, target_suffix=".obj"):
    source = quad_grid()
    target = source.with_vertices(apply_transform(random_rigid(7), source.vertices * [1.2, 0.9, 1.3]))
    write_mesh(source, tmp_path / "source.obj")
    write_mesh(target, tmp_path / f"target{target_suffix}")
    frames = []
    for i, strength in enumerate([0.3, 1.0, 0.6]):
        path = tmp_path / "frames" / f"f{i:04d}.ply"
        path.parent.mkdir(exist_ok=True)
        write_mesh(source.with_vertices(expression(source, strength)), path)
        frames.append(path)
    return source, target, frames


def test_cli_writes_one_mesh_per_frame_in_the_targets_topology_and_format(tmp_path):
    source, target, frames = make_inputs(tmp_path, ".obj")
    out = tmp_path / "out"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "stages.transfer",
            "--source-neutral",
            str(tmp_path / "source.obj"),
            "--source-frames",
            *map(str, frames),
            "--target-neutral",
            str(tmp_path / "target.obj"),
            "--out-dir",
            str(out),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in out.iterdir()) == ["f0000.obj", "f0001.obj", "f0002.obj"]
    reread_target = read_mesh(tmp_path / "target.obj")
    for frame_path in frames:
        result = read_mesh(out / f"{frame_path.stem}.obj")
        assert result.same_topology(reread_target)
        np.testing.assert_allclose(result.corner_uvs, reread_target.corner_uvs)
        reread_source = read_mesh(tmp_path / "source.obj")
        (expected,) = transfer_stage.transfer(reread_source, [read_mesh(frame_path).vertices], reread_target)
        np.testing.assert_array_equal(result.vertices, expected)


def test_factorization_happens_once_per_call(tmp_path, monkeypatch):
    _, _, frames = make_inputs(tmp_path)
    built = []
    original = transfer_stage.VTCSolver.__init__

    def counting_init(self, *args, **kwargs):
        built.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(transfer_stage.VTCSolver, "__init__", counting_init)
    code = transfer_stage.main(
        [
            "--source-neutral",
            str(tmp_path / "source.obj"),
            "--source-frames",
            *map(str, frames),
            "--target-neutral",
            str(tmp_path / "target.obj"),
            "--out-dir",
            str(tmp_path / "out"),
        ]
    )
    assert code == 0 and built == [1]


@pytest.mark.parametrize("problem", ["other-topology-frame", "garbage-frame", "nan-frame", "missing-target"])
def test_bad_inputs_fail_before_writing_anything_and_name_the_file(tmp_path, capsys, problem):
    source, _, frames = make_inputs(tmp_path)
    bad = frames[1]
    target = tmp_path / "target.obj"
    if problem == "other-topology-frame":
        write_mesh(quad_grid(nx=8, ny=7), bad)
    elif problem == "garbage-frame":
        bad.write_bytes(b"\x00garbage" * 30)
    elif problem == "nan-frame":
        vertices = source.vertices.copy()
        vertices[3] = np.nan
        bad = bad.with_suffix(".obj")
        frames[1] = bad
        write_mesh(source.with_vertices(vertices), bad)
    else:
        target = tmp_path / "no-such-target.obj"
        bad = target
    code = transfer_stage.main(
        [
            "--source-neutral",
            str(tmp_path / "source.obj"),
            "--source-frames",
            *map(str, frames),
            "--target-neutral",
            str(target),
            "--out-dir",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert str(bad) in err and err.startswith("error: ")
    assert not (tmp_path / "out").exists()


def test_inputs_are_never_modified(tmp_path):
    _, _, frames = make_inputs(tmp_path)
    inputs = [tmp_path / "source.obj", tmp_path / "target.obj", *frames]
    before = {p: p.read_bytes() for p in inputs}
    assert (
        transfer_stage.main(
            [
                "--source-neutral",
                str(inputs[0]),
                "--source-frames",
                *map(str, frames),
                "--target-neutral",
                str(inputs[1]),
                "--out-dir",
                str(tmp_path / "out"),
            ]
        )
        == 0
    )
    assert {p: p.read_bytes() for p in inputs} == before


def test_obj_frames_that_repeat_the_first_frames_faces_read_fast_and_the_same(tmp_path):
    """read_frames parses only the vertex lines of OBJ frames whose face lines repeat a checked frame's;
    what it returns, and what it refuses, is what reading each frame in full gives."""
    source = quad_grid()
    paths = []
    for i, strength in enumerate([0.2, 0.5, 1.0]):
        paths.append(tmp_path / f"f{i}.obj")
        write_mesh(source.with_vertices(expression(source, strength)), paths[-1])
    frames = transfer_stage.read_frames(source, paths)
    for frame, path in zip(frames, paths, strict=True):
        np.testing.assert_array_equal(frame, read_mesh(path).vertices)
    # same face lines, but a NaN coordinate: named, as in full reading
    text = paths[2].read_text().splitlines()
    first_v = next(i for i, line in enumerate(text) if line.startswith("v "))
    nan = text.copy()
    nan[first_v] = "v nan 0 0"
    paths[2].write_text("\n".join(nan) + "\n")
    with pytest.raises(ValueError, match="NaN or infinite"):
        transfer_stage.read_frames(source, paths)
    # same face lines, one vertex line fewer: the full reading's topology error
    paths[2].write_text("\n".join(text[:first_v] + text[first_v + 1 :]) + "\n")
    with pytest.raises(ValueError, match="topology|vertex that does not exist"):
        transfer_stage.read_frames(source, paths)


def binary_ply(vertices, faces, order="<", kind="double", extra=True) -> bytes:
    """A PLY as other tools write it: ``kind`` coordinates, ``order`` bytes, normals and a colour."""
    names = ["x", "y", "z"] + ("nx ny nz red".split() if extra else [])
    kinds = [kind] * 3 + (["float"] * 3 + ["uchar"] if extra else [])
    numpy_kinds = {"double": "f8", "float": "f4", "uchar": "u1"}
    record = np.dtype([(n, order + numpy_kinds[k]) for n, k in zip(names, kinds, strict=True)])
    rows = np.zeros(len(vertices), record)
    for axis, column in zip("xyz", vertices.T, strict=True):
        rows[axis] = column
    header = ["ply", f"format {'binary_little_endian' if order == '<' else 'binary_big_endian'} 1.0"]
    header += [f"element vertex {len(vertices)}"] + [
        f"property {k} {n}" for k, n in zip(kinds, names, strict=True)
    ]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    face_bytes = b"".join(
        np.array([len(f)], "u1").tobytes() + np.array(f, order + "i4").tobytes() for f in faces
    )  # fmt: skip
    return ("\n".join(header) + "\n").encode() + rows.tobytes() + face_bytes


@pytest.mark.parametrize(("order", "kind"), [("<", "double"), (">", "float")])
def test_ply_frames_that_repeat_the_first_frames_header_and_faces_read_fast_and_the_same(
    tmp_path, monkeypatch, order, kind
):
    """read_frames reads only the vertex records of binary PLY frames whose header and faces repeat a
    checked frame's; what it returns, and what it refuses, is what reading each frame in full gives."""
    import stages.core.frames as frames_module

    read_in_full = []
    monkeypatch.setattr(frames_module, "read_mesh", lambda path: read_in_full.append(path) or read_mesh(path))
    source = quad_grid()
    faces = np.split(source.face_vertex_indices, np.cumsum(source.face_vertex_counts)[:-1])
    paths = []
    for i, strength in enumerate([0.2, 0.5, 1.0]):
        paths.append(tmp_path / f"f{i}.ply")
        paths[-1].write_bytes(binary_ply(expression(source, strength), faces, order, kind))
    frames = transfer_stage.read_frames(source, paths)
    for frame, path in zip(frames, paths, strict=True):
        np.testing.assert_array_equal(frame, read_mesh(path).vertices)
        assert frame.dtype == np.float64
    assert read_in_full == paths[:1]
    # same header and faces, but a NaN coordinate: named, as in full reading
    moved = expression(source, 1.0)
    moved[3, 1] = np.nan
    paths[2].write_bytes(binary_ply(moved, faces, order, kind))
    with pytest.raises(ValueError, match="NaN or infinite"):
        transfer_stage.read_frames(source, paths)
    # same header, other faces: read in full, and the topology error
    paths[2].write_bytes(binary_ply(expression(source, 1.0), [f[::-1] for f in faces], order, kind))
    with pytest.raises(ValueError, match="topology"):
        transfer_stage.read_frames(source, paths)


def test_a_pairs_frames_are_gathered_as_links_made_anew_each_time(tmp_path):
    """stages.collect_frames: every job's files in one folder, hard links where the file system allows;
    made anew, so that a frame taken out of a job leaves the folder; a name two jobs made is refused."""
    from stages.collect_frames import collect_frames

    jobs = [tmp_path / "chunks" / name for name in ("chunk_000", "chunk_001")]
    for k, job in enumerate(jobs):
        job.mkdir(parents=True)
        for frame in (2 * k, 2 * k + 1):
            (job / f"f{frame:04d}.obj").write_text(f"frame {frame}\n")
        (job / ".snakemake_timestamp").write_text("")  # Snakemake's own, not a frame
    out = tmp_path / "frames"
    assert collect_frames(jobs, out) == 4
    assert sorted(p.name for p in out.iterdir()) == [f"f{k:04d}.obj" for k in range(4)]
    assert (out / "f0003.obj").read_text() == "frame 3\n"
    assert (out / "f0003.obj").stat().st_ino == (jobs[1] / "f0003.obj").stat().st_ino
    (jobs[1] / "f0003.obj").unlink()
    assert collect_frames(jobs, out) == 3 and not (out / "f0003.obj").exists()
    (jobs[1] / "f0000.obj").write_text("again\n")
    with pytest.raises(ValueError, match="another job already made f0000.obj"):
        collect_frames(jobs, out)


def test_stages_in_one_process_run_in_order_and_the_first_failure_ends_the_job(tmp_path, capsys):
    """stages.one_process (a transfer job maps its frames, then scores them, in one process): each stage
    as `python -m` runs it; a stage's error stops the stages after it, with its exit status."""
    from stages.one_process import main

    job = tmp_path / "chunk_000"
    job.mkdir()
    (job / "f0000.obj").write_text("frame 0\n")
    first, second = tmp_path / "first", tmp_path / "second"
    gather = ["stages.collect_frames", "--out"]
    assert main([*gather, str(first), str(job), "--then", *gather, str(second), str(first)]) == 0
    assert (second / "f0000.obj").read_text() == "frame 0\n"  # the second read what the first made
    missing, third = tmp_path / "no_such_job", tmp_path / "third"
    assert main([*gather, str(second), str(missing), "--then", *gather, str(third), str(job)]) == 2
    assert "error:" in capsys.readouterr().err and not third.exists()
    with pytest.raises(SystemExit, match="usage"):
        main(["--then", "stages.collect_frames"])
