"""A capture's weights: each frame as the neutral plus a weighted sum of the capture's own shapes.

When a capture holds both a performance (``frames/``) and a shape set
(``shapes/``), each frame's weights are solved in the source's own space,
before any transfer: the shapes' offsets from the neutral are the basis, the
neutral the origin, and the weights minimise ``‖Σ w_k (S_k − S) − (F − S)‖²``
with ``0 ≤ w_k ≤ 1`` (bounded least squares). The same weights then drive the
target's transferred shapes (stages/rig_export.py): the target's rig plays the
source's performance, and an animator can edit its curves.

The basis is reduced once to its K × K Cholesky factor ``R`` (``BᵀB = RᵀR``),
so a frame costs a K-variable problem, not a 3V-row one: the objective
``‖Bw − d‖²`` equals ``‖Rw − R⁻ᵀBᵀd‖²`` up to a constant. A shape set whose
shapes are not independent (one shape the sum of others) is an error naming
them, since its weights would not be unique.

What the weights explain is reported per frame: ``explained = 1 − ‖d − Bw‖ /
‖d‖`` (1 for a frame that is exactly a mix of the shapes; a still frame, d = 0,
counts as explained).

    python -m stages.shape_weights --neutral N.obj --shapes S1.obj [...] --frames F1.obj [...] \\
        --out weights.json [--names names.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_json_atomically
from stages.core.frames import read_frames
from stages.core.mesh_io import MeshError, read_mesh

BOUND_SLACK = 1e-9  # an unconstrained weight this far outside [0, 1] is rounding, and clipped
INDEPENDENCE = 1e-10  # a Cholesky pivot below this share of the largest: a dependent shape


class DependentShapesError(ValueError):
    """The shape set holds a shape that the others already make (weights would not be unique)."""


@dataclass
class ShapeBasis:
    """The shape set as a bounded least-squares basis, reduced once to its Cholesky factor."""

    neutral: np.ndarray  # (V, 3)
    offsets: np.ndarray  # (K, V, 3): each shape minus the neutral
    factor: np.ndarray  # (K, K) upper triangular R, BᵀB = RᵀR

    @classmethod
    def of(cls, neutral: np.ndarray, shapes: np.ndarray, names: list[str]) -> ShapeBasis:
        offsets = np.asarray(shapes, dtype=np.float64) - neutral
        basis = offsets.reshape(len(offsets), -1)
        gram = basis @ basis.T
        scale = max(float(np.max(np.diag(gram))), 1e-300)
        for k, norm in enumerate(np.diag(gram)):
            if norm <= INDEPENDENCE * scale:
                raise DependentShapesError(f"shape {names[k]!r} does not move the neutral")
        try:
            lower = np.linalg.cholesky(gram)
        except np.linalg.LinAlgError:
            lower = None
        if lower is None or np.min(np.diag(lower) ** 2) <= INDEPENDENCE * scale:
            raise DependentShapesError(dependent_shapes_message(basis, names))
        return cls(np.asarray(neutral, dtype=np.float64), offsets, lower.T)

    def weights(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(weights (F, K) in [0, 1], explained (F,)) for frames (F, V, 3)."""
        from scipy.linalg import solve_triangular
        from scipy.optimize import lsq_linear

        k = len(self.offsets)
        basis = self.offsets.reshape(k, -1)
        motion = (np.asarray(frames, dtype=np.float64) - self.neutral).reshape(len(frames), -1)
        along = basis @ motion.T  # Bᵀd for every frame: one (K x 3V) by (3V x F) product
        projected = solve_triangular(self.factor, along, trans="T", lower=False)  # R⁻ᵀBᵀd
        # where the unconstrained optimum is already within [0, 1] it is the bounded one too: only the
        # frames outside take the bounded solver (about 2 ms each for 53 shapes)
        free = solve_triangular(self.factor, projected, lower=False).T
        inside = np.all((free >= -BOUND_SLACK) & (free <= 1 + BOUND_SLACK), axis=1)
        weights = np.clip(free, 0.0, 1.0)
        for f in np.flatnonzero(~inside):
            weights[f] = lsq_linear(self.factor, projected[:, f], bounds=(0.0, 1.0), method="bvls").x
        # ‖d − Bw‖² = ‖d‖² − 2 wᵀBᵀd + ‖Rw‖², without forming the (F, 3V) residual
        moved = np.einsum("fn,fn->f", motion, motion)
        fitted = weights @ self.factor.T
        left = moved - 2 * np.einsum("fk,kf->f", weights, along) + np.einsum("fk,fk->f", fitted, fitted)
        residual = np.sqrt(np.maximum(left, 0.0))
        explained = np.where(moved > 0, 1.0 - residual / np.sqrt(np.maximum(moved, 1e-300)), 1.0)
        return weights, explained

    def mix(self, weights: np.ndarray) -> np.ndarray:
        """The neutral plus the weighted shapes, (F, V, 3), for weights (F, K)."""
        return self.neutral + np.einsum("fk,kvd->fvd", weights, self.offsets)


def dependent_shapes_message(basis: np.ndarray, names: list[str]) -> str:
    """Which shapes the others already make: the largest entries of the normalised Gram matrix's
    eigenvector of least eigenvalue (the mix that comes nearest to no motion at all)."""
    unit = basis / np.linalg.norm(basis, axis=1, keepdims=True)
    _, vectors = np.linalg.eigh(unit @ unit.T)
    direction = vectors[:, 0]
    involved = [names[i] for i in np.argsort(-np.abs(direction))[:4] if abs(direction[i]) > 0.1]
    return (
        f"the shapes {', '.join(involved)} are not independent (one is a mix of the others), so a frame's "
        "weights would not be unique; remove one of them"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.shape_weights", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--neutral", required=True, type=Path, help="the capture's neutral")
    parser.add_argument("--shapes", required=True, nargs="+", type=Path, help="the capture's shapes/ files")
    parser.add_argument("--frames", required=True, nargs="+", type=Path, help="the capture's frames/ files")
    parser.add_argument("--out", required=True, type=Path, help="weights.json")

    def work(args: argparse.Namespace) -> None:
        neutral = read_mesh(args.neutral)
        shapes = np.stack(read_frames(neutral, args.shapes))
        frames = np.stack(read_frames(neutral, args.frames))
        names = [p.stem for p in args.shapes]
        start = time.perf_counter()
        basis = ShapeBasis.of(neutral.vertices, shapes, names)
        weights, explained = basis.weights(frames)
        seconds = time.perf_counter() - start
        write_json_atomically(
            args.out,
            {
                "shapes": names,
                "frames": [p.stem for p in args.frames],
                "weights": np.round(weights, 7).tolist(),
                "explained": np.round(explained, 6).tolist(),
            },  # the solve time goes to the log alone: two runs give the same file
        )
        print(
            f"{len(frames)} frames on {len(names)} shapes in {seconds:.3f} s; the weights explain "
            f"{explained.mean():.1%} of the motion on average (worst frame {explained.min():.1%})",
            file=sys.stderr,
        )

    return run_stage(parser, argv, work, errors=(MeshError, DependentShapesError))


if __name__ == "__main__":
    exit_now(main())
