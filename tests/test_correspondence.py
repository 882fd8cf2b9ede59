"""The 3D correspondence chain: alignment, landmarks, cylinder, mesh image, resampling, topology, transfer."""

from __future__ import annotations

import json

import numpy as np
import pytest

from stages.chain import correspond
from stages.core import mesh_image_file
from stages.core.cylinder import cylindrical_mesh, face_frame
from stages.core.landmarks import LandmarkError, Landmarks, closest_points, read_landmarks, snap_to_surface
from stages.core.mesh_image_file import ImageExtent, read_exr, write_exr
from stages.core.similarity import AlignmentError, apply_transform, rigid_motions, similarity_transform
from stages.datasets.demo import BROAD, actor, demo_weights, grid_face
from stages.datasets.remesh import remesh
from stages.evaluation.metrics import error_bins, per_vertex_error
from stages.mesh_image import mesh_image
from stages.resample import sample_exact
from stages.topology import correct_topology
from tests.meshes import quad_grid, random_rigid


@pytest.fixture(scope="module")
def face():
    return actor()


def test_similarity_is_recovered_exactly_and_never_reflects():
    points = np.random.default_rng(0).normal(size=(30, 3))
    motion = random_rigid(4, with_scale=True)
    np.testing.assert_allclose(
        similarity_transform(points, apply_transform(motion, points)), motion, atol=1e-12
    )
    mirrored = points * [-1, 1, 1]
    assert np.linalg.det(similarity_transform(points, mirrored)[:3, :3]) > 0
    with pytest.raises(AlignmentError, match="collinear"):
        similarity_transform(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [3, 2, 1]))


def test_a_batch_of_rigid_motions_is_each_frames_own_fit():
    """Parts' per-frame motions (teeth, eyeballs, the jaw model's skin) are fitted as one batch, by the
    same arithmetic as one frame's fit (core.similarity's one core): the same bits."""
    rng = np.random.default_rng(1)
    points = rng.normal(size=(40, 3))
    motions = [random_rigid(k) for k in range(6)]
    frames = np.stack([apply_transform(m, points) + 1e-3 * rng.normal(size=points.shape) for m in motions])
    frames[0] = points * [-1, 1, 1]  # a mirror image: the nearest rotation, never a reflection
    batch = rigid_motions(points, frames)
    each = np.stack([similarity_transform(points, frame, scale=False) for frame in frames])
    assert np.array_equal(batch, each)
    assert (np.linalg.det(batch[:, :3, :3]) > 0).all()
    with pytest.raises(AlignmentError, match="collinear"):
        rigid_motions(np.outer(np.arange(5.0), [1, 2, 3]), np.outer(np.arange(5.0), [3, 2, 1])[None])


@pytest.mark.parametrize(
    "content, message",
    [
        ({"layout": "ibug68", "points": [[0, 0, 0]] * 10}, "needs 68 points"),
        ({"layout": "ibug68", "points": [[i, 0.0] for i in range(68)]}, "3 coordinates"),
        ({"layout": "ibug68", "points": [[i, 0, float("nan")] for i in range(68)]}, "NaN"),
        ({"layout": "ibug68", "points": [[1, 2, 3]] * 68}, "duplicates"),
        ({"layout": "dlib5", "points": []}, "not supported"),
        ("not json at all {", "not valid JSON"),
    ],
    ids=["count", "dimensions", "nan", "duplicates", "layout", "garbage"],
)
def test_bad_landmark_files_are_named_and_explained(tmp_path, content, message):
    path = tmp_path / "landmarks.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content).replace("NaN", "NaN"))
    with pytest.raises(LandmarkError, match=message) as error:
        read_landmarks(path)
    assert str(path) in str(error.value)


def test_landmarks_far_from_the_surface_are_refused_and_near_ones_snapped(face):
    landmarks = face.landmarks()
    nudged = Landmarks(landmarks.points + face.mesh.vertices.std() * 1e-3, landmarks.extra)
    snapped = snap_to_surface(face.mesh, nudged, "test")
    # the landmarks lie on the smooth surface; the mesh cuts corners by up to ~0.1 cm at the nose
    np.testing.assert_allclose(snapped.points, landmarks.points, atol=0.2)
    wrong_units = Landmarks(landmarks.points * 10, landmarks.extra)
    with pytest.raises(LandmarkError, match="off the mesh surface.*units"):
        snap_to_surface(face.mesh, wrong_units, "cm-as-mm.json")


def test_face_frame_puts_the_face_ahead_and_the_seam_behind(face):
    frame = face_frame(face.landmarks())
    np.testing.assert_allclose(frame.rotation @ frame.rotation.T, np.eye(3), atol=1e-12)
    nose = frame.project(face.landmarks().points[[30]])[0]
    assert abs(nose[0]) < 0.1 and nose[2] > frame.radius  # about straight ahead, in front of the axis
    u = frame.project(face.mesh.vertices)[:, 0]
    assert np.abs(u).max() < np.pi - 0.5  # the whole face stays away from the seam at +-pi
    np.testing.assert_allclose(
        frame.unproject(frame.project(face.mesh.vertices)), face.mesh.vertices, atol=1e-12
    )


def test_mesh_image_matches_exact_ray_casting(face):
    frame = face_frame(face.landmarks())
    flat = cylindrical_mesh(face.mesh, frame)
    extent = ImageExtent.around(flat.vertices, 1024)
    xyz, covered = mesh_image(flat, frame, extent)
    assert xyz.dtype == np.float32
    s, v = extent.pixel_centres()
    ss, vv = np.meshgrid(s, v)
    exact, hit = sample_exact(flat, face.mesh.vertices, np.stack([ss.ravel(), vv.ravel()], 1))
    hit = hit.reshape(covered.shape)
    assert (hit == covered).mean() > 0.999
    both = hit & covered
    error = np.linalg.norm(xyz[both] - exact.reshape(xyz.shape)[both], axis=1)
    size = np.linalg.norm(np.ptp(face.mesh.vertices, axis=0))
    assert error.mean() < 1e-4 * size and np.percentile(error, 99) < 2e-3 * size


def test_the_mesh_image_file_reads_back_what_was_written_from_memory_or_disk(face, tmp_path):
    frame = face_frame(face.landmarks())
    flat = cylindrical_mesh(face.mesh, frame)
    extent = ImageExtent.around(flat.vertices, 256)
    xyz, covered = mesh_image(flat, frame, extent)
    path = tmp_path / "mesh_image.exr"
    write_exr(path, xyz, covered, extent)
    remembered = read_exr(path)  # the process that wrote it (one correspondence job)
    mesh_image_file._written.clear()
    from_disk = read_exr(path)  # any other
    for got in (remembered, from_disk):
        assert np.array_equal(got[0], xyz) and np.array_equal(got[1], covered) and got[2] == extent
    write_exr(path, xyz, covered, extent)
    write_exr(tmp_path / "other.exr", xyz + 1, covered, extent)
    (tmp_path / "other.exr").replace(path)  # replaced by another writer: the file, not the memory
    assert np.array_equal(read_exr(path)[0], xyz + 1)


def test_topology_correction_drops_unmatched_vertices_and_their_faces():
    grid = quad_grid(nx=5, ny=4)
    matched = np.ones(grid.n_vertices, bool)
    matched[0] = False  # a corner: one quad uses it
    reduced, kept = correct_topology(grid, matched)
    assert reduced.n_faces == grid.n_faces - 1 and 0 not in kept
    np.testing.assert_array_equal(reduced.vertices, grid.vertices[kept])
    assert reduced.face_vertex_indices.max() < reduced.n_vertices


def self_mapping_bins(source, target, sampler, frame_index=18):
    landmarks = source.landmarks()
    chain = correspond(source.mesh, landmarks, target, landmarks, sampler=sampler)
    retarget = chain.retargeter(target)
    expressive = source.expression(demo_weights(30)[frame_index])
    result = chain.to_target_frame(retarget.frame(expressive))
    _, corners, weights = closest_points(source.mesh, target.vertices)
    truth = np.einsum("nk,nkd->nd", weights, (expressive - source.mesh.vertices)[corners])
    error, _ = per_vertex_error(truth, result - target.vertices)
    return error_bins(error), np.linalg.norm(result - target.vertices - truth, axis=1)


def test_self_mapping_through_the_whole_chain_is_exact_with_ray_casting(face):
    bins, distance = self_mapping_bins(face, face.mesh, "exact")
    assert bins["<0.1%"] >= 0.99, bins


def test_self_mapping_through_the_mesh_image(face):
    # measured at 2048 px: 63 % of moving vertices under E = 0.1 %, 96 % under 2 %
    bins, distance = self_mapping_bins(face, face.mesh, "mesh_image")
    assert bins["<0.1%"] >= 0.5 and bins[">=2%"] <= 0.06, bins
    assert distance.mean() < 3e-3  # measured 0.0015 cm


def test_self_mapping_onto_a_remeshed_copy(face):
    # another topology of the same surface: the displacement errors are tiny in
    # length (measured mean 0.004 cm on a 30 cm face) but large relative to small motions
    target = remesh(face.mesh, 0.8)
    bins, distance = self_mapping_bins(face, target, "mesh_image")
    assert distance.mean() < 0.01 and np.percentile(distance, 95) < 0.03
    assert bins["<0.1%"] + bins["0.1-0.5%"] + bins["0.5-2%"] >= 0.6, bins


def test_cross_person_transfer_on_synthetic_faces_follows_the_expression(face):
    target = grid_face(BROAD, 44, 50, seed=2)
    chain = correspond(face.mesh, face.landmarks(), target.mesh, target.landmarks())
    retarget = chain.retargeter(target.mesh)
    weights = demo_weights(30)[18]
    result = chain.to_target_frame(retarget.frame(face.expression(weights)))
    # the same expression field on the target's own parameters is a close (not exact) reference
    reference = target.expression(weights)
    error = np.linalg.norm(result - reference, axis=1)
    motion = np.linalg.norm(reference - target.mesh.vertices, axis=1)
    assert error.mean() < 0.15 * motion.mean(), (error.mean(), motion.mean())


def test_ict_cross_identity_onto_a_remeshed_target(ict):
    face = ict.face_region()
    landmark_vertices = ict.info["idx_to_landmark_verts"]
    source_landmarks = Landmarks(face.vertices[landmark_vertices])
    person = ict.face_region(
        ict.vertices(identity={"identity003": 1.5, "identity007": -1.0, "identity001": 0.8})
    )
    target = remesh(person, 0.8)
    target_landmarks = Landmarks(closest_points(target, person.vertices[landmark_vertices])[0])
    chain = correspond(face, source_landmarks, target, target_landmarks)
    retarget = chain.retargeter(target)
    _, corners, weights = closest_points(person, target.vertices)
    expressive = ict.vertices(expression={"jawOpen": 1.0})[: face.n_vertices]
    result = chain.to_target_frame(retarget.frame(expressive))
    reference = target.vertices + np.einsum("nk,nkd->nd", weights, (expressive - face.vertices)[corners])
    error = np.linalg.norm(result - reference, axis=1)
    # measured: mean 0.046 cm, p95 0.17 cm; the mean error vector (drift) 0.02 cm
    assert error.mean() <= 0.05, error.mean()
    assert np.linalg.norm((result - reference).mean(0)) < 0.03


def test_what_the_source_keeps_still_the_result_keeps_still_and_the_rest_is_vtcs():
    """VTC's least squares spreads its residual over the mesh (retarget.hold_still): a vertex whose
    source point keeps still ends at the target's neutral moved by the source's displacement there;
    where the source moves beyond STILL_FADE of its size the result is VTC's own, and a self-map's
    results are left as they are."""
    from stages.retarget import STILL_FADE, STILL_MOTION, hold_still

    rng = np.random.default_rng(3)
    source = rng.normal(size=(200, 3))
    target = source * 1.3 + 0.5
    size = float(np.linalg.norm(np.ptp(source, axis=0)))
    motion = np.zeros((2, 200, 3))
    motion[:, 100:] = rng.normal(size=(2, 100, 3))
    motion[:, 100:] *= 2 * STILL_FADE * size / np.linalg.norm(motion[:, 100:], axis=2, keepdims=True)
    motion[1, :50] = 0.5 * STILL_MOTION * size / np.sqrt(3)  # barely moving: still, held to it
    deformed = source + motion
    leaked = target + motion + rng.normal(scale=0.01 * size, size=(2, 200, 3))
    held = hold_still(leaked, target, source, deformed)
    np.testing.assert_allclose(held[:, :100], (target + motion)[:, :100], atol=1e-12)
    np.testing.assert_array_equal(held[:, 100:], leaked[:, 100:])
    exact = target + motion
    np.testing.assert_allclose(hold_still(exact, target, source, deformed), exact, atol=1e-12)
