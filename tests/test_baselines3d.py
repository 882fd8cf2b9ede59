"""The 3D baselines: deformation transfer and expression cloning, on the same footing as VTC."""

from __future__ import annotations

import numpy as np
import pytest

from stages.core.baselines3d import DeformationTransfer, ExpressionCloning
from stages.core.vtc import vtc_transfer
from tests.meshes import expression, quad_grid


def size(vertices):
    return float(np.linalg.norm(np.ptp(vertices, axis=0)))


@pytest.mark.parametrize("method", ["deformation_transfer", "expression_cloning"])
def test_self_mapping_is_exact(method):
    grid = quad_grid()
    frame = expression(grid)
    if method == "deformation_transfer":
        result = DeformationTransfer(grid.vertices, grid).transfer(frame)
    else:
        result = ExpressionCloning(grid.vertices, grid).transfer(frame)
    assert np.abs(result - frame).max() <= 1e-8 * size(grid.vertices)


def test_deformation_transfer_is_pinned_and_does_not_drift():
    source = quad_grid()
    target = source.with_vertices(source.vertices * [1.1, 0.95, 1.3] + [30.0, -5.0, 2.0])
    solver = DeformationTransfer(source.vertices, target)
    for strength in (0.3, 1.0):
        frame = expression(source, strength)
        result = solver.transfer(frame)
        expected = target.vertices.mean(0) + (frame - source.vertices).mean(0)
        np.testing.assert_allclose(result.mean(0), expected, atol=1e-9 * size(target.vertices))
    np.testing.assert_allclose(solver.transfer(source.vertices), target.vertices, atol=1e-9)


def test_on_ict_faces_vtc_comes_closest_to_the_additive_reference(ict):
    source = ict.face_region()
    target = ict.face_region(ict.vertices(identity={"identity003": 1.5, "identity007": -1.0}))
    frame = ict.vertices(expression={"jawOpen": 1.0})[: source.n_vertices]
    reference = target.vertices + (frame - source.vertices)
    errors = {
        "vtc": vtc_transfer(source.vertices, frame, target),
        "deformation_transfer": DeformationTransfer(source.vertices, target).transfer(frame),
        "expression_cloning": ExpressionCloning(source.vertices, target).transfer(frame),
    }
    mean = {name: np.linalg.norm(out - reference, axis=1).mean() for name, out in errors.items()}
    # measured: vtc 0.026 cm, deformation transfer 0.031 cm, expression cloning 0.035 cm
    assert mean["vtc"] < mean["deformation_transfer"] < mean["expression_cloning"] < 0.05, mean


@pytest.mark.parametrize("method", ["deformation_transfer", "expression_cloning"])
def test_baselines_run_through_the_whole_correspondence_chain(method):
    from stages.chain import correspond
    from stages.datasets.demo import BROAD, actor, demo_weights, grid_face

    source, target = actor(), grid_face(BROAD, 44, 50, seed=2)
    chain = correspond(source.mesh, source.landmarks(), target.mesh, target.landmarks())
    retarget = chain.retargeter(target.mesh)
    retarget_baseline = chain.retargeter(target.mesh, method=method)
    weights = demo_weights(30)[18]
    vtc = chain.to_target_frame(retarget.frame(source.expression(weights)))
    other = chain.to_target_frame(retarget_baseline.frame(source.expression(weights)))
    motion = np.linalg.norm(vtc - target.mesh.vertices, axis=1).mean()
    # on the same correspondence the methods agree to within a fraction of the motion
    assert np.linalg.norm(other - vtc, axis=1).mean() < 0.3 * motion
