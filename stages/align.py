"""Similarity alignment from corresponding points (rotation, uniform scale, translation).

The least-squares similarity by SVD of the points' cross-covariance (Challis
1995, the paper's [32]; in the closed form of Umeyama 1991, which also rules
out reflections). Points: (N, 3) arrays in correspondence, N >= 3, not all on
one line.
"""

from __future__ import annotations

import numpy as np


class AlignmentError(ValueError):
    """The points cannot define a similarity transform."""


def similarity_transform(moving: np.ndarray, fixed: np.ndarray) -> np.ndarray:
    """The 4 x 4 matrix T = [sR | t] minimising sum ||s R moving_i + t - fixed_i||^2."""
    moving = np.asarray(moving, dtype=np.float64)
    fixed = np.asarray(fixed, dtype=np.float64)
    if moving.shape != fixed.shape or moving.ndim != 2 or moving.shape[1] != 3:
        raise AlignmentError(f"need two (N, 3) point sets of one shape, got {moving.shape} and {fixed.shape}")
    if len(moving) < 3:
        raise AlignmentError(f"need at least 3 corresponding points, got {len(moving)}")
    if not (np.isfinite(moving).all() and np.isfinite(fixed).all()):
        raise AlignmentError("corresponding points contain NaN or infinite values")
    mu_m, mu_f = moving.mean(0), fixed.mean(0)
    a, b = moving - mu_m, fixed - mu_f
    u, sigma, vt = np.linalg.svd(b.T @ a / len(a))
    if sigma[1] <= 1e-12 * max(sigma[0], 1e-300):
        raise AlignmentError("the corresponding points are (nearly) collinear; rotation is undefined")
    reflect = np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt)) or 1.0])
    rotation = u @ reflect @ vt
    scale = np.trace(np.diag(sigma) @ reflect) / (a**2).sum(1).mean()
    matrix = np.eye(4)
    matrix[:3, :3] = scale * rotation
    matrix[:3, 3] = mu_f - scale * rotation @ mu_m
    return matrix


def apply_transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (N, 3) mapped by a 4 x 4 affine matrix."""
    return points @ matrix[:3, :3].T + matrix[:3, 3]
