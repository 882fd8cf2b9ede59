"""The least-squares similarity between two point sets (Umeyama), as 4 x 4 matrices.

Aligns a target onto the source by their feature points (paper Sect. V-A), the
source onto the target when they share a mesh, and photos' points in 2D.
"""

from __future__ import annotations

import numpy as np


class AlignmentError(ValueError):
    """The points cannot define a similarity transform."""


def similarity_transform(moving: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """The matrix T = [sR | t] minimising sum ||s R moving_i + t - fixed_i||^2.

    4 x 4 for 3D points, 3 x 3 for 2D ones.
    """
    moving = np.asarray(moving, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64)
    if moving.shape != fixed.shape or moving.ndim != 2 or moving.shape[1] not in (2, 3):
        raise AlignmentError(
            f"need two (N, 3) or (N, 2) point sets of one shape, got {moving.shape} and {fixed.shape}"
        )
    dimension = moving.shape[1]
    if len(moving) < dimension:
        raise AlignmentError(f"need at least {dimension} corresponding points, got {len(moving)}")
    if not (np.isfinite(moving).all() and np.isfinite(fixed).all()):
        raise AlignmentError("corresponding points contain NaN or infinite values")
    mu_m, mu_f = moving.mean(0), fixed.mean(0)
    a, b = moving - mu_m, fixed - mu_f
    u, sigma, vt = np.linalg.svd(b.T @ a / len(a))
    if sigma[1] <= 1e-12 * max(sigma[0], 1e-300):
        raise AlignmentError("the corresponding points are (nearly) collinear; rotation is undefined")
    reflect = np.diag([1.0] * (dimension - 1) + [np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ reflect @ vt
    scale = np.trace(np.diag(sigma) @ reflect) / (a**2).sum(1).mean()
    matrix = np.eye(dimension + 1)
    matrix[:dimension, :dimension] = scale * rotation
    matrix[:dimension, dimension] = mu_f - scale * rotation @ mu_m
    return matrix


def apply_transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4 x 4 affine matrix, or (N, 2) by a 3 x 3 one."""
    d = len(matrix) - 1
    return points @ matrix[:d, :d].T + matrix[:d, d]


def rigid_transform(moving: np.ndarray, fixed: np.ndarray, trim: float = 0.0, rounds: int = 6) -> np.ndarray:
    """The 4 x 4 rotation and translation minimising sum ||R moving_i + t - fixed_i||^2 (Kabsch).

    With ``trim`` > 0 the fit is repeated on the ``1 - trim`` share of points it
    fits best, so that points which deform (skin over a rigid bone) do not drag
    it: where most points only move rigidly, the result is their rigid motion
    exactly, and the identity where they do not move at all.
    """
    moving = np.asarray(moving, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64)
    if moving.shape != fixed.shape or moving.ndim != 2 or moving.shape[1] != 3 or len(moving) < 3:
        raise AlignmentError(
            f"need two (N >= 3, 3) point sets of one shape, got {moving.shape}, {fixed.shape}"
        )
    chosen = np.arange(len(moving))
    for _ in range(rounds if trim > 0 else 1):
        mu_m, mu_f = moving[chosen].mean(0), fixed[chosen].mean(0)
        u, _, vt = np.linalg.svd((fixed[chosen] - mu_f).T @ (moving[chosen] - mu_m))
        reflect = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
        rotation = u @ reflect @ vt
        matrix = np.eye(4)
        matrix[:3, :3] = rotation
        matrix[:3, 3] = mu_f - rotation @ mu_m
        if trim <= 0:
            break
        residual = np.linalg.norm(apply_transform(matrix, moving) - fixed, axis=1)
        keep = max(3, int(np.ceil((1 - trim) * len(moving))))
        best = np.sort(np.argpartition(residual, keep - 1)[:keep])
        if np.array_equal(best, chosen):
            break
        chosen = best
    return matrix
