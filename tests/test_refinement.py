"""The dense refinement of the correspondence (stages/refine.py), on small meshes with a known answer."""

from __future__ import annotations

import numpy as np

from stages.core.landmarks import Landmarks
from stages.core.similarity import apply_transform
from stages.core.vtc import Tents
from stages.refine import refine_correspondence
from tests.meshes import quad_grid, triangulated


def small_turn() -> np.ndarray:
    """What landmark noise leaves of an alignment: a degree's turn and a shift of a tenth of an edge."""
    angle = np.radians(1.0)
    turn = np.eye(4)
    turn[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    turn[:3, 3] = [0.05, -0.03, 0.02]
    return turn


def bumpy(nx: int = 30, ny: int = 26):
    """A grid with bumps of several sizes at unsymmetric places: a surface whose shape fixes where
    each point is, as a face's does (a plane or a cap of a sphere would let points slide)."""
    grid = quad_grid(nx, ny)
    v = grid.vertices.copy()
    for (x, y), height, width in (((3.0, 2.5), 1.5, 1.5), ((7.5, 5.5), 1.0, 1.0), ((6.0, 2.0), -0.8, 0.8)):
        v[:, 2] += height * np.exp(-((v[:, 0] - x) ** 2 + (v[:, 1] - y) ** 2) / (2 * width**2))
    return grid.with_vertices(v)


def test_a_slid_correspondence_is_pulled_back_to_the_truth():
    source = bumpy()
    edge = 10.0 / 29
    # the same surface on other faces, left slightly turned and shifted as a landmark alignment leaves it
    turn = small_turn()
    target = triangulated(source).with_vertices(apply_transform(turn, source.vertices))
    truth = target.vertices  # vertex i's partner is target vertex i
    picked = np.arange(0, source.n_vertices, 37)
    noisy = truth[picked] + np.random.default_rng(1).normal(scale=0.2 * edge, size=(len(picked), 3))
    refined = refine_correspondence(source, Landmarks(source.vertices[picked]), target, Landmarks(noisy))
    slide = np.linalg.norm(refined.points - truth, axis=1)
    # what the landmarks' alignment alone gives (the source where it is) against the refined map
    before = np.linalg.norm(source.vertices - truth, axis=1)
    assert before.mean() > 0.2 * edge
    # the shape pulls the map back: to less than half its slide, and less than the landmarks' noise
    assert slide.mean() < 0.5 * before.mean() and slide.mean() < 0.15 * edge, slide.mean() / edge


def test_a_one_to_one_map_stays_one_to_one():
    source = bumpy()
    # another person: the same grid, wider, the bump higher and moved; every source vertex must find
    # its own place on it, no two the same, and no face of the map folded over
    other = source.vertices * [1.1, 0.95, 1.0]
    other[:, 2] += 0.8 * np.exp(-((other[:, 0] - 7.0) ** 2 + (other[:, 1] - 3.0) ** 2) / 4.0)
    target = triangulated(source).with_vertices(other)
    picked = np.arange(0, source.n_vertices, 37)
    refined = refine_correspondence(
        source, Landmarks(source.vertices[picked]), target, Landmarks(other[picked])
    )
    assert refined.kept_share > 0.8
    mapped = source.with_vertices(refined.points)
    before = Tents.of(source).vertex_normals(source.vertices)
    after = Tents.of(mapped).vertex_normals(mapped.vertices)
    assert ((before * after).sum(1) > 0).all()  # no vertex's ring turned over
    tents = Tents.of(source)
    ratio = np.linalg.norm(
        mapped.vertices[tents.tail] - mapped.vertices[tents.head], axis=1
    ) / np.linalg.norm(source.vertices[tents.tail] - source.vertices[tents.head], axis=1)
    assert ratio.min() > 0.1  # no two neighbours collapsed onto one point
    # the landmarks are soft: kept near, but the shape decides at the border, where the target is wider
    assert np.median(np.linalg.norm(refined.points[picked] - other[picked], axis=1)) < 0.3
