"""Quality figures: the paper's per-vertex error E (its appendix) and its bins.

For a self-mapping (the target is the source neutral, maybe remeshed), each
target vertex's ground-truth motion is the source's motion at the same
surface point, and

    E = | |V_TE - V_TN| / |V_SE - V_SN| - 1 |,

the relative error of the displacement's length. It is meaningful only where
the source moves: ``moving`` selects vertices whose ground-truth displacement
exceeds ``MOVING_FRACTION`` of the largest one.
"""

from __future__ import annotations

import numpy as np

BIN_EDGES = (0.001, 0.005, 0.02)  # the paper's Fig. 11: < 0.1 %, 0.1-0.5 %, 0.5-2 %, >= 2 %
BIN_NAMES = ("<0.1%", "0.1-0.5%", "0.5-2%", ">=2%")
MOVING_FRACTION = 0.01


def per_vertex_error(
    true_displacement: np.ndarray, displacement: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """E for every vertex that moves, and the mask of those vertices."""
    true_length = np.linalg.norm(true_displacement, axis=1)
    moving = true_length > MOVING_FRACTION * true_length.max()
    error = np.abs(np.linalg.norm(displacement[moving], axis=1) / true_length[moving] - 1)
    return error, moving


def error_bins(error: np.ndarray) -> dict[str, float]:
    """Fraction of vertices in each of the paper's bins."""
    index = np.searchsorted(BIN_EDGES, error, side="right")
    counts = np.bincount(index, minlength=len(BIN_NAMES))
    return {name: float(c) / max(len(error), 1) for name, c in zip(BIN_NAMES, counts, strict=True)}
