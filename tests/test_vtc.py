"""The VTC solver: exact self-mapping, rigid invariance, scale consistency, no drift, degenerate input."""

from __future__ import annotations

import numpy as np
import pytest

from stages.core.mesh_io import Mesh
from stages.core.similarity import apply_transform
from stages.core.vtc import (
    DegenerateMeshError,
    RepeatedFactor,
    SourceNeutral,
    Tents,
    VertexNormals,
    VTCSolver,
    vtc_transfer,
)
from stages.transfer import transfer
from tests.meshes import expression, quad_grid, random_rigid, triangulated, uv_sphere


def jittered_sphere() -> Mesh:
    sphere = uv_sphere()
    return sphere.with_vertices(
        sphere.vertices + np.random.default_rng(2).normal(scale=0.01, size=(sphere.n_vertices, 3))
    )


def face_size(mesh: Mesh) -> float:
    return float(np.linalg.norm(np.ptp(mesh.vertices, axis=0)))


@pytest.mark.parametrize("make", [quad_grid, lambda: triangulated(quad_grid()), lambda: jittered_sphere()])
def test_mapping_an_expression_onto_the_source_itself_reproduces_it(make):
    neutral = make()
    frame = expression(neutral)
    result = vtc_transfer(neutral.vertices, frame, neutral)
    assert np.abs(result - frame).max() <= 1e-8 * face_size(neutral)


def test_quad_rings_are_edge_neighbours_not_diagonals():
    grid = quad_grid(nx=5, ny=4)
    tents = Tents.of(grid)
    interior = 1 * 4 + 1  # vertex (1, 1)
    ring = sorted(tents.head[tents.tail == interior].tolist())
    assert ring == [1, 4 + 0, 4 + 2, 2 * 4 + 1]
    twin = Tents.of(triangulated(grid))
    assert len(twin.head[twin.tail == interior]) > 4  # the triangulated twin gains diagonals


def test_uniform_scaling_is_encoded_as_a_scaled_identity():
    neutral = jittered_sphere()
    source = SourceNeutral(Tents.of(neutral), neutral.vertices)
    transforms = source.transforms(2.5 * neutral.vertices)
    np.testing.assert_allclose(transforms, np.broadcast_to(2.5 * np.eye(3), transforms.shape), atol=1e-12)


def test_a_frame_without_expression_gives_the_target_back_exactly():
    source = quad_grid()
    target = source.with_vertices(source.vertices * [1.2, 0.9, 1.4] + 3.0)
    (result,) = transfer(source, [source.vertices], target)
    assert np.abs(result - target.vertices).max() <= 1e-9 * face_size(target)


def polygons() -> Mesh:
    """A pentagon, a hexagon, a triangle and two quads on a gently curved sheet."""
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.random((12, 2)) * 10, np.zeros(12)])
    points[:, 2] = 0.05 * points[:, 0] ** 2
    counts = np.array([5, 6, 3, 4, 4])
    indices = np.array([0, 1, 2, 3, 4, 4, 5, 6, 7, 8, 9, 9, 10, 11, 0, 2, 5, 7, 1, 3, 6, 8])
    return Mesh(points, counts, indices)


@pytest.mark.parametrize("make", [quad_grid, lambda: triangulated(quad_grid()), polygons])
def test_normals_do_not_depend_on_where_the_mesh_is(make):
    """Far from the origin (a scan in world coordinates), products of coordinates would cancel."""
    mesh = make()
    tents = Tents.of(mesh)
    here = tents.vertex_normals(mesh.vertices)
    far = tents.vertex_normals(mesh.vertices + [3e4, -2e4, 1e4])
    assert np.abs(far - here).max() <= 1e-9  # measured: 1.1e-12 to 1.4e-12 (Newell's corner sum: 6e-8)


def flat_with_an_isolated_vertex() -> Mesh:
    """A flat grid in the z = 0 plane (normals with exact zeros, signs of zero included) and one vertex
    that no face uses."""
    grid = quad_grid()
    return Mesh(np.vstack([grid.vertices * [1, 1, 0], [[9, 9, 9]]]), grid.face_vertex_counts,
                grid.face_vertex_indices)  # fmt: skip


@pytest.mark.parametrize(
    "make",
    [quad_grid, lambda: triangulated(quad_grid()), polygons, jittered_sphere, flat_with_an_isolated_vertex],
)
def test_the_numpy_normals_are_the_tents_normals_bit_for_bit(make):
    """The USD export writes VertexNormals' normals, the VTCs stand on Tents': one set of numbers."""
    mesh = make()
    moved = mesh.vertices if make is flat_with_an_isolated_vertex else expression(mesh)
    for vertices in (mesh.vertices, moved):
        ours, theirs = VertexNormals.of(mesh)(vertices), Tents.of(mesh).vertex_normals(vertices)
        assert ours.tobytes() == theirs.tobytes()


def test_result_is_invariant_to_rigid_motion_of_the_source_pair():
    source = quad_grid()
    frame = expression(source)
    target = source.with_vertices(source.vertices * [1.1, 0.95, 1.3])
    (reference,) = transfer(source, [frame], target)
    motion = random_rigid(seed=3)
    moved = source.with_vertices(apply_transform(motion, source.vertices))
    (result,) = transfer(moved, [apply_transform(motion, frame)], target)
    assert np.abs(result - reference).max() <= 1e-8 * face_size(target)


def test_result_follows_a_rigid_motion_of_the_target():
    source = quad_grid()
    frame = expression(source)
    target = source.with_vertices(source.vertices * [1.1, 0.95, 1.3])
    (reference,) = transfer(source, [frame], target)
    motion = random_rigid(seed=5)
    moved_target = target.with_vertices(apply_transform(motion, target.vertices))
    (result,) = transfer(source, [frame], moved_target)
    assert np.abs(result - apply_transform(motion, reference)).max() <= 1e-8 * face_size(target)


def test_translation_is_pinned_to_the_source_motion_and_never_drifts():
    source = quad_grid()
    target = source.with_vertices(source.vertices * [1.1, 0.95, 1.3] + [40.0, -7.0, 3.0])
    frames = [expression(source, strength) for strength in (0.2, 0.6, 1.0)]
    solver = VTCSolver(target)
    for frame in frames:
        result = vtc_transfer(source.vertices, frame, target, solver)
        expected = target.vertices.mean(0) + (frame - source.vertices).mean(0)
        np.testing.assert_allclose(result.mean(0), expected, atol=1e-10 * face_size(target))


def two_parts() -> Mesh:
    """A grid and a sphere in one mesh, as a head with separate eyeballs is."""
    grid, ball = quad_grid(), jittered_sphere()
    return Mesh(
        np.concatenate([grid.vertices, ball.vertices + [5.0, 4.0, 3.0]]),
        np.concatenate([grid.face_vertex_counts, ball.face_vertex_counts]),
        np.concatenate([grid.face_vertex_indices, ball.face_vertex_indices + grid.n_vertices]),
    )


def test_disconnected_parts_each_keep_their_place():
    mesh = two_parts()
    tents = Tents.of(mesh)
    assert tents.n_parts == 2
    frame = expression(mesh)
    frame[quad_grid().n_vertices :] += [0.3, 0.0, 0.0]  # the eyeball also moves on its own
    result = vtc_transfer(mesh.vertices, frame, mesh)
    assert np.abs(result - frame).max() <= 1e-8 * face_size(mesh)


def test_isolated_vertices_follow_the_mean_motion_and_do_not_disturb_the_rest():
    grid = quad_grid()
    mesh = Mesh(
        np.concatenate([grid.vertices, [[100.0, 100.0, 100.0]]]),
        grid.face_vertex_counts,
        grid.face_vertex_indices,
    )
    frame = np.concatenate([expression(grid), [[100.0, 100.0, 100.0]]])
    result = vtc_transfer(mesh.vertices, frame, mesh)
    assert np.abs(result[:-1] - frame[:-1]).max() <= 1e-8 * face_size(grid)
    np.testing.assert_allclose(result[-1], mesh.vertices[-1] + (frame[:-1] - grid.vertices).mean(0))


def test_non_manifold_edges_are_encoded_and_reproduced():
    grid = quad_grid(nx=6, ny=5)
    # a fin: one extra quad hanging off an interior edge, which is then shared by three faces
    a, b = 2 * 5 + 2, 2 * 5 + 3
    extra = grid.vertices[[a, b]] + [0.0, 0.0, 3.0]
    mesh = Mesh(
        np.concatenate([grid.vertices, extra]),
        np.concatenate([grid.face_vertex_counts, [4]]),
        np.concatenate([grid.face_vertex_indices, [a, b, grid.n_vertices + 1, grid.n_vertices]]),
    )
    frame = expression(mesh)
    result = vtc_transfer(mesh.vertices, frame, mesh)
    assert np.abs(result - frame).max() <= 1e-8 * face_size(mesh)


def test_nan_coordinates_are_an_error_naming_the_vertices():
    mesh = quad_grid()
    broken = mesh.vertices.copy()
    broken[7] = np.nan
    with pytest.raises(DegenerateMeshError, match=r"target neutral: 1 vertices \(7\).*NaN"):
        VTCSolver(mesh.with_vertices(broken))
    with pytest.raises(DegenerateMeshError, match="source frame.*NaN"):
        vtc_transfer(mesh.vertices, broken, mesh)


def test_a_vertex_with_only_zero_area_faces_is_an_error_naming_it():
    # three collinear vertices: the one face has no area and no normal
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [5, 5, 0], [6, 5, 0], [5, 6, 0]])
    mesh = Mesh(vertices, np.array([3, 3]), np.array([0, 1, 2, 3, 4, 5]))
    with pytest.raises(DegenerateMeshError, match=r"3 vertices \(0, 1, 2\).*span less than 3D"):
        VTCSolver(mesh)


def test_a_zero_area_face_beside_good_ones_is_tolerated():
    grid = quad_grid()
    ny = 10
    a, m, b = 2 * ny + 3, 3 * ny + 3, 4 * ny + 3  # three interior vertices in one row
    vertices = grid.vertices.copy()
    vertices[m] = (vertices[a] + vertices[b]) / 2  # now exactly collinear
    mesh = Mesh(
        vertices,
        np.concatenate([grid.face_vertex_counts, [3]]),
        np.concatenate([grid.face_vertex_indices, [a, m, b]]),
    )  # a zero-area sliver
    frame = expression(mesh)
    result = vtc_transfer(mesh.vertices, frame, mesh)
    assert np.abs(result - frame).max() <= 1e-8 * face_size(mesh)


@pytest.mark.parametrize("solves", [None, 1], ids=["cholespy", "feral"])
def test_a_perfectly_regular_lattice_is_refused_and_a_jittered_one_works(solves):
    sphere = uv_sphere()  # symmetric: its tips absorb alternating modes
    with pytest.raises(DegenerateMeshError, match="singular beyond translation"):
        VTCSolver(sphere, solves=solves)
    jitter = np.random.default_rng(0).normal(scale=1e-4 * face_size(sphere), size=sphere.vertices.shape)
    jittered = sphere.with_vertices(sphere.vertices + jitter)
    frame = expression(jittered)
    assert np.abs(vtc_transfer(jittered.vertices, frame, jittered) - frame).max() <= 1e-8 * face_size(sphere)


def test_both_sparse_solvers_give_the_same_frame():
    neutral = jittered_sphere()
    frame = expression(neutral)
    results = []
    for solves in (None, 1):  # a factor for many frames (cholespy), for a few (feral)
        solver = VTCSolver(neutral, solves=solves)
        source = SourceNeutral(solver.tents, neutral.vertices)
        results.append(solver.solve(source.transforms(frame), source.part_displacement(frame)))
    assert np.abs(results[0] - frame).max() <= 1e-8 * face_size(neutral)
    assert np.abs(results[1] - results[0]).max() <= 1e-10 * face_size(neutral)


@pytest.mark.parametrize("solves", [None, 1])
def test_frames_solved_together_are_each_frames_own_solve(solves):
    # a mesh with two parts and an isolated vertex: every per-frame term of the batch is exercised
    grid = quad_grid()
    other = grid.vertices + [0.0, 0.0, 2.0]
    neutral = Mesh(
        np.concatenate([grid.vertices, other, [[9.0, 9.0, 9.0]]]),
        np.concatenate([grid.face_vertex_counts] * 2),
        np.concatenate([grid.face_vertex_indices, grid.face_vertex_indices + grid.n_vertices]),
    )
    neutral = neutral.with_vertices(
        neutral.vertices + np.random.default_rng(5).normal(scale=0.01, size=neutral.vertices.shape)
    )
    solver = VTCSolver(neutral, solves=solves)
    source = SourceNeutral(solver.tents, neutral.vertices)
    frames = [expression(neutral, amount) + [0.1 * amount, 0.0, 0.0] for amount in (0.2, 0.5, 1.0, -0.3)]
    one_by_one = [solver.solve(source.transforms(f), source.part_displacement(f)) for f in frames]
    together = solver.solve(*source.frames(frames))
    assert together.shape == (len(frames), neutral.n_vertices, 3)
    assert np.abs(together - np.stack(one_by_one)).max() <= 1e-12 * face_size(neutral)
    # a self-map, exact but for the isolated vertex (it moves by the mean displacement)
    assert np.abs(together[-1][:-1] - frames[-1][:-1]).max() <= 1e-8 * face_size(neutral)


def test_solving_one_coordinate_gives_that_column_of_the_full_solve():
    neutral = jittered_sphere()
    solver = VTCSolver(neutral)
    source = SourceNeutral(solver.tents, neutral.vertices)
    frame = expression(neutral)
    transforms, shift = source.transforms(frame), source.part_displacement(frame)
    full = solver.solve(transforms, shift)
    heights = solver.solve(transforms, shift, coordinates=(2,))
    assert heights.shape == (neutral.n_vertices, 1)
    assert np.abs(heights - full[:, 2:]).max() <= 1e-12 * face_size(neutral)


def test_frames_of_one_pattern_are_analysed_once_and_each_solves_as_alone():
    """The 2D frames of a video: each warps the target anew and holds a boundary of its own. Kept on
    one pattern (the union of their free vertices as unknowns, the others fixed), their factorizations
    share one analysis, and each frame's solution is its own solve's."""
    grid = quad_grid(16, 14)
    ij = np.stack(np.meshgrid(np.arange(16), np.arange(14), indexing="ij"), -1).reshape(-1, 2)
    rng = np.random.default_rng(3)
    repeated = RepeatedFactor()
    frees = [(ij.min(1) >= 2) & (ij.max(1) <= 12), (ij.min(1) >= 3) & (ij[:, 0] <= 13) & (ij[:, 1] <= 11)]
    union = np.logical_or.reduce(frees)
    for free in frees:
        neutral = grid.with_vertices(grid.vertices + [0.0, 0.0, 0.3] * rng.normal(size=grid.vertices.shape))
        source = SourceNeutral(Tents.of(neutral), neutral.vertices)
        transforms = source.transforms(expression(neutral))
        boundary = expression(neutral)[~free]
        alone = VTCSolver(neutral, fixed=~free, solves=1).solve(transforms, fixed_positions=boundary)
        shared = VTCSolver(neutral, fixed=~free, solves=1, unknowns=union, repeated=repeated)
        solved = shared.solve(transforms, fixed_positions=boundary)
        assert np.abs(solved - alone).max() <= 1e-10 * face_size(grid)
    assert repeated.solver.symbolic_call_count == 1
    with pytest.raises(ValueError, match="every vertex that is not fixed"):
        VTCSolver(grid, fixed=~frees[0], unknowns=frees[1])


def test_a_repeated_pattern_gives_feral_the_same_matrix_bit_for_bit():
    """RepeatedFactor sets a new matrix's values into the last one's CscMatrix where the pattern is the
    same (rather than sorting its triplets anew): feral gets what from_scipy makes, entry for entry, on
    the same pattern again, on a pattern of its own, and on the first pattern once more."""
    import feral
    import scipy.sparse as sp

    rng = np.random.default_rng(5)

    def system(pattern_seed: int, values_seed: int) -> sp.csr_matrix:
        b = sp.random(300, 300, density=0.02, random_state=pattern_seed, format="csr")
        b.data = np.random.default_rng(values_seed).normal(size=b.nnz)
        # B B^T in floating point need not be symmetric in its last bits: the lower triangle is read
        return (b @ b.T + sp.identity(300) * rng.uniform(1, 2)).tocsr()

    repeated = RepeatedFactor()
    last_given, last_seed = None, None
    for pattern_seed, values_seed in [(1, 1), (1, 2), (1, 3), (2, 4), (2, 5), (1, 6)]:
        matrix = system(pattern_seed, values_seed)
        given, expected = repeated.matrix(matrix), feral.from_scipy(matrix, symmetric="full")
        assert (given is last_given) == (pattern_seed == last_seed)  # the values set into the last one
        last_given, last_seed = given, pattern_seed
        for field in ("indptr", "row_idx", "values"):
            assert np.array_equal(getattr(given, field)(), getattr(expected, field)()), (pattern_seed, field)
        status, _ = repeated.solver.factor(given)
        assert status == feral.FactorStatus.SUCCESS
    assert repeated.solver.symbolic_call_count == 3  # one analysis per change of pattern


@pytest.mark.parametrize("region", ["face", "head"])
def test_ict_self_mapping_is_exact_for_real_expressions(ict, region):
    names = ["jawOpen", "eyeBlink_L", "mouthSmile_R", "browInnerUp_L"]
    neutral = ict.face_region() if region == "face" else ict.neutral
    solver = VTCSolver(neutral)
    for name in names:
        frame = ict.vertices(expression={name: 1.0})
        frame = frame[: neutral.n_vertices]
        result = vtc_transfer(neutral.vertices, frame, neutral, solver)
        assert np.abs(result - frame).max() <= 1e-8 * face_size(neutral), name


def test_ict_cross_identity_transfer_is_close_to_the_additive_reference(ict):
    source = ict.face_region()
    target = ict.face_region(ict.vertices(identity={"identity003": 1.5, "identity007": -1.0}))
    frame = ict.face_region(ict.vertices(expression={"jawOpen": 0.8, "mouthSmile_L": 0.6})).vertices
    (result,) = transfer(source, [frame], target, align=False)
    reference = target.vertices + (frame - source.vertices)
    error = np.linalg.norm(result - reference, axis=1)
    moved = np.linalg.norm(frame - source.vertices, axis=1)
    # a deformation transfer comes close to, not exactly onto, the additive model's answer
    assert error.mean() < 0.05 and error.mean() < 0.2 * moved.mean(), (error.mean(), moved.mean())
    np.testing.assert_allclose(result.mean(0), reference.mean(0), atol=1e-9)  # no drift


def test_a_face_given_twice_changes_nothing():
    grid = quad_grid()
    twice = Mesh(
        grid.vertices,
        np.concatenate([grid.face_vertex_counts, grid.face_vertex_counts[:1]]),
        np.concatenate([grid.face_vertex_indices, grid.face_vertex_indices[:4]]),
    )
    solver = VTCSolver(twice)
    source = SourceNeutral(solver.tents, twice.vertices)
    moved = twice.vertices * [1.0, 1.1, 1.0] + [0.0, 0.0, 0.3]
    result = solver.solve(source.transforms(moved), source.part_displacement(moved))
    np.testing.assert_allclose(result, moved, atol=1e-9)
