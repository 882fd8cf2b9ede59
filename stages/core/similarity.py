"""The least-squares similarity between two point sets (Umeyama), as 4 x 4 matrices.

Aligns a target onto the source by their feature points (paper Sect. V-A), the
source onto the target when they share a mesh, and photos' points in 2D.
"""

from __future__ import annotations

import numpy as np


class AlignmentError(ValueError):
    """The points cannot define a similarity transform."""


def similarity_transform(moving: np.ndarray, fixed: np.ndarray, scale: bool = True) -> np.ndarray:
    """The matrix T = [sR | t] minimising sum ||s R moving_i + t - fixed_i||^2.

    4 x 4 for 3D points, 3 x 3 for 2D ones. ``scale=False``: the rigid motion (s = 1), for
    parts that move as one piece (teeth, eyeballs).
    """
    moving = np.asarray(moving, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64)
    if moving.shape != fixed.shape or moving.ndim != 2 or moving.shape[1] not in (2, 3):
        raise AlignmentError(
            f"need two (N, 3) or (N, 2) point sets of one shape, got {moving.shape} and {fixed.shape}"
        )
    return _umeyama(moving, fixed[None], scale)[0]


def rigid_motions(rest: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(N, 4, 4): :func:`similarity_transform` with ``scale=False`` from ``rest`` (P, 3) to each of
    ``frames`` (N, P, 3), as one batch: a capture's per-frame part motions (teeth, eyeballs, the jaw
    model's skin regions) cost a Python loop of small SVDs otherwise (bench_whole_head's speed table)."""
    rest, frames = np.asarray(rest, dtype=np.float64), np.asarray(frames, dtype=np.float64)
    if frames.ndim != 3 or frames.shape[1:] != rest.shape or rest.shape[1:] != (3,):
        shapes = f"{rest.shape} and {frames.shape}"
        raise AlignmentError(f"need (P >= 3, 3) points and (N, P, 3) frames of them, got {shapes}")
    return _umeyama(rest, frames, scale=False)


def _umeyama(moving: np.ndarray, fixed: np.ndarray, scale: bool) -> np.ndarray:
    """(N, d + 1, d + 1): the least-squares similarity (or rigid motion) from ``moving`` (P, d) to each
    of ``fixed`` (N, P, d), the one core of both callers above."""
    dimension = moving.shape[1]
    if len(moving) < dimension:
        raise AlignmentError(f"need at least {dimension} corresponding points, got {len(moving)}")
    if not (np.isfinite(moving).all() and np.isfinite(fixed).all()):
        raise AlignmentError("corresponding points contain NaN or infinite values")
    mu_m, mu_f = moving.mean(0), fixed.mean(1)
    a, b = moving - mu_m, fixed - mu_f[:, None]
    # a matrix product per item: the same bits as one item's b.T @ a (a batched einsum sums otherwise)
    u, sigma, vt = np.linalg.svd(np.swapaxes(b, 1, 2) @ a / len(a))
    if (sigma[:, 1] <= 1e-12 * np.maximum(sigma[:, 0], 1e-300)).any():
        raise AlignmentError("the corresponding points are (nearly) collinear; rotation is undefined")
    # u @ diag(1, ..., 1, sign det(u vt)): the nearest rotation, never a reflection
    reflect = np.sign(np.linalg.det(u @ vt))
    reflect[reflect == 0] = 1.0
    u[:, :, -1] *= reflect[:, None]
    rotation = u @ vt
    factor = np.ones(len(fixed))
    if scale:
        sigma[:, -1] *= reflect
        factor = sigma.sum(1) / (a**2).sum(1).mean()
    matrix = np.repeat(np.eye(dimension + 1)[None], len(fixed), axis=0)
    linear = factor[:, None, None] * rotation
    matrix[:, :dimension, :dimension] = linear
    matrix[:, :dimension, dimension] = mu_f - linear @ mu_m
    return matrix


def apply_transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4 x 4 affine matrix, or (N, 2) by a 3 x 3 one."""
    d = len(matrix) - 1
    return points @ matrix[:d, :d].T + matrix[:d, d]


def off_rigid(moving: np.ndarray, fixed: np.ndarray) -> float:
    """RMS distance of ``fixed`` from the best rigid motion of ``moving``: 0 for a part that moved as
    one piece."""
    fitted = apply_transform(similarity_transform(moving, fixed, scale=False), moving)
    return float(np.sqrt(((fitted - fixed) ** 2).sum(1).mean()))
