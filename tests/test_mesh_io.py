"""Mesh files in and out: polygons, vertex order, coordinates and UVs survive; bad files get clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stages.core.mesh_io import Mesh, MeshError, read_mesh, write_mesh
from tests.meshes import quad_grid, triangulated, uv_sphere


def canonical(mesh: Mesh):
    """Polygons (and their corner UVs) each rotated to start at their smallest vertex.

    pymeshlab may return a polygon starting at another corner; the polygon,
    its orientation and its corners' UVs are what must survive.
    """
    polygons, uvs = [], []
    for start, count in zip(mesh.face_starts, mesh.face_vertex_counts, strict=True):
        corners = np.arange(start, start + count)
        shift = int(np.argmin(mesh.face_vertex_indices[corners]))
        corners = np.roll(corners, -shift)
        polygons.append(tuple(mesh.face_vertex_indices[corners].tolist()))
        if mesh.corner_uvs is not None:
            uvs.append(mesh.corner_uvs[corners])
    return polygons, (np.concatenate(uvs) if uvs else None)


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".off"])
@pytest.mark.parametrize("make", [quad_grid, uv_sphere, lambda: triangulated(quad_grid())])
def test_round_trip_keeps_polygons_order_and_coordinates(tmp_path, suffix, make):
    mesh = make()
    # coordinates with all 17 digits, to see that nothing is rounded
    mesh = mesh.with_vertices(
        mesh.vertices + np.random.default_rng(1).normal(size=mesh.vertices.shape) * 1e-3
    )
    path = tmp_path / f"mesh{suffix}"
    write_mesh(mesh, path)
    back = read_mesh(path)
    assert back.n_vertices == mesh.n_vertices
    np.testing.assert_array_equal(back.vertices, mesh.vertices)
    assert np.array_equal(np.sort(back.face_vertex_counts), np.sort(mesh.face_vertex_counts))
    assert np.array_equal(back.face_vertex_counts, mesh.face_vertex_counts)  # face order kept
    polys, uvs = canonical(back)
    want_polys, want_uvs = canonical(mesh)
    assert polys == want_polys
    if suffix in (".obj", ".ply") and want_uvs is not None:
        # MeshLab holds UVs in float32, so they come back to float32 precision
        np.testing.assert_allclose(uvs, want_uvs, atol=1e-7)


def test_obj_corner_uvs_are_read_as_written_by_hand(tmp_path):
    # a quad and a triangle sharing an edge, with a UV seam on vertex 3
    path = tmp_path / "hand.obj"
    path.write_text(
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 2 0\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvt 0.5 0.5\nvt 0.9 0.9\n"
        "f 1/1 2/2 3/3 4/4\nf 4/6 3/3 5/5\n"
    )
    mesh = read_mesh(path)
    assert mesh.face_vertex_counts.tolist() == [4, 3]
    polys, uvs = canonical(mesh)
    assert polys == [(0, 1, 2, 3), (2, 4, 3)]
    want = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [1, 1], [0.5, 0.5], [0.9, 0.9]])
    np.testing.assert_allclose(uvs, want, atol=1e-7)


def test_ict_neutral_round_trips_through_obj(tmp_path, ict):
    mesh = ict.neutral
    assert mesh.n_vertices == 26719 and mesh.n_faces == 26384
    assert set(np.unique(mesh.face_vertex_counts).tolist()) == {3, 4}
    write_mesh(mesh, tmp_path / "head.obj")
    back = read_mesh(tmp_path / "head.obj")
    np.testing.assert_array_equal(back.vertices, mesh.vertices)
    polys, uvs = canonical(back)
    want_polys, want_uvs = canonical(mesh)
    assert polys == want_polys
    np.testing.assert_array_equal(uvs, want_uvs)


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "empty"),
        (b"\x00\x01\x02garbage\xff" * 50, "cannot be read"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n", "cannot be read"),
    ],
    ids=["empty", "binary-garbage", "truncated-ply"],
)
def test_unreadable_files_are_named_in_the_error(tmp_path, content, message):
    suffix = ".ply" if content.startswith(b"ply") else ".obj"
    path = tmp_path / f"broken{suffix}"
    path.write_bytes(content)
    with pytest.raises(MeshError, match=message) as error:
        read_mesh(path)
    assert str(path) in str(error.value)


def test_missing_file_and_point_cloud_are_clear_errors(tmp_path):
    with pytest.raises(MeshError, match="no such mesh file"):
        read_mesh(tmp_path / "nothing.obj")
    cloud = tmp_path / "cloud.obj"
    cloud.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(MeshError, match="no faces"):
        read_mesh(cloud)


def test_ply_refuses_uv_seams_on_polygons_instead_of_losing_them(tmp_path):
    mesh = quad_grid()
    seamed = Mesh(mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices, mesh.corner_uvs.copy())
    seamed.corner_uvs[2] += 0.5  # an interior vertex now has two UVs
    with pytest.raises(MeshError, match="UV seams.*obj"):
        write_mesh(seamed, tmp_path / "seamed.ply")
    write_mesh(seamed, tmp_path / "seamed.obj")
    np.testing.assert_allclose(
        canonical(read_mesh(tmp_path / "seamed.obj"))[1], canonical(seamed)[1], atol=1e-7
    )


def test_writing_is_atomic_and_leaves_no_partial_file(tmp_path):
    mesh = quad_grid()
    bad = Mesh(mesh.vertices, np.array([300]), np.arange(300) % mesh.n_vertices)
    with pytest.raises(MeshError):
        write_mesh(bad, tmp_path / "big.ply")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_a_quad_remesh_reads_back_with_every_polygon(tmp_path, suffix):
    # pymeshlab's own polygon rebuild merges some quads of such a mesh (3596 quads came back as 3584
    # polygons), and on re-reading the merged ones did not return: polygons are read from the file
    from stages.datasets.demo import actor
    from stages.datasets.remesh import remesh

    quads = remesh(actor().mesh, edge_fraction=0.9, quads=True)
    write_mesh(quads, tmp_path / f"quads{suffix}")
    again = read_mesh(tmp_path / f"quads{suffix}")
    assert again.n_faces == quads.n_faces
    np.testing.assert_array_equal(again.face_vertex_counts, quads.face_vertex_counts)
    assert again.same_topology(read_mesh(tmp_path / f"quads{suffix}"))
    write_mesh(again, tmp_path / f"twice{suffix}")
    assert read_mesh(tmp_path / f"twice{suffix}").same_topology(again)


def test_a_mesh_that_cannot_be_read_leaves_the_working_directory_where_it_was(tmp_path, monkeypatch):
    """pymeshlab moves the process into the file's folder to load it and left it there on a failure: a
    stage would then write its relative outputs into the user's input folder."""
    inputs = tmp_path / "captures" / "actor" / "frames"
    inputs.mkdir(parents=True)
    (inputs / "f0002.obj").write_bytes(b"\x00\xffnot a mesh" * 100)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(MeshError, match="cannot be read as a mesh"):
        read_mesh(inputs / "f0002.obj")
    assert Path.cwd() == tmp_path


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_plain_files_are_read_without_pymeshlab_to_its_very_numbers(tmp_path, suffix):
    """OBJ and binary PLY files of positions and polygons, what the stages write, are parsed by
    mesh_io alone: pymeshlab's import and plugins cost every job 0.3 s (issue #31). Files with more
    (vertex colours here) still go through pymeshlab."""
    import subprocess
    import sys

    from stages.core.mesh_io import _read_with_pymeshlab

    sphere = uv_sphere()
    noisy = sphere.vertices + np.random.default_rng(2).normal(size=sphere.vertices.shape) * 1e-3
    mesh = Mesh(noisy, sphere.face_vertex_counts, sphere.face_vertex_indices)
    path = tmp_path / f"plain{suffix}"
    write_mesh(mesh, path)
    ours, theirs = read_mesh(path), _read_with_pymeshlab(path)
    for got, want in ((ours, theirs), (ours, mesh)):
        np.testing.assert_array_equal(got.vertices, want.vertices)
        np.testing.assert_array_equal(got.face_vertex_counts, want.face_vertex_counts)
        assert canonical(got)[0] == canonical(want)[0]
    code = "import sys; import stages.core.mesh_io as m; m.read_mesh(sys.argv[1]); print(list(sys.modules))"
    run = [sys.executable, "-c", code, str(path)]
    loaded = subprocess.run(run, capture_output=True, text=True, check=True).stdout
    assert "'pymeshlab'" not in loaded
    if suffix == ".obj":  # with vertex colours: pymeshlab's reading, the same positions
        coloured = tmp_path / "coloured.obj"
        lines = path.read_text().splitlines()
        coloured.write_text(
            "\n".join(f"{line} 0.5 0.5 0.5" if line.startswith("v ") else line for line in lines)
        )
        np.testing.assert_array_equal(read_mesh(coloured).vertices, ours.vertices)
