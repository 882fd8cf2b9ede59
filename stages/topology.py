"""Topology correction (paper Sect. V-A.4): drop source vertices the target does not cover.

Source vertices without a partner on the target, the faces that use them, and
vertices left in no face are removed, so that the reduced source and the
resampled target share one topology and every vertex has a VTC on both.

    python -m stages.topology --source-mesh S.obj --correspondence correspondence.npz \\
        --out-source S_reduced.obj --out-target T_resampled.obj --out-index-map kept.npy

``kept.npy`` lists, for each reduced vertex, its index in the source mesh.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_npy_atomically
from stages.core.mesh_io import Mesh, MeshError, read_mesh, write_mesh


def correct_topology(source: Mesh, matched: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The reduced source mesh and, per reduced vertex, its source index."""
    face = np.repeat(np.arange(source.n_faces), source.face_vertex_counts)
    bad_face = np.zeros(source.n_faces, dtype=bool)
    np.logical_or.at(bad_face, face, ~matched[source.face_vertex_indices])
    corner_keep = ~bad_face[face]
    indices = source.face_vertex_indices[corner_keep]
    kept = np.unique(indices)
    if len(kept) == 0:
        raise ValueError("no source face is covered by the target: check the landmarks and alignment")
    new_index = np.full(source.n_vertices, -1, dtype=np.int64)
    new_index[kept] = np.arange(len(kept))
    uvs = None if source.corner_uvs is None else source.corner_uvs[corner_keep]
    reduced = Mesh(source.vertices[kept], source.face_vertex_counts[~bad_face], new_index[indices], uvs)
    return reduced, kept


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.topology", description=__doc__.split("\n")[0])
    parser.add_argument("--source-mesh", required=True, type=Path)
    parser.add_argument("--correspondence", required=True, type=Path)
    parser.add_argument("--out-source", required=True, type=Path)
    parser.add_argument("--out-target", required=True, type=Path)
    parser.add_argument("--out-index-map", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        source = read_mesh(args.source_mesh)
        data = np.load(args.correspondence)
        reduced, kept = correct_topology(source, data["matched"])
        for path in (args.out_source, args.out_target, args.out_index_map):
            path.parent.mkdir(parents=True, exist_ok=True)
        write_mesh(reduced, args.out_source)
        write_mesh(reduced.with_vertices(data["target_points"][kept]), args.out_target)
        write_npy_atomically(args.out_index_map, kept)
        print(f"topology: kept {len(kept)} of {source.n_vertices} source vertices", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(MeshError, ValueError))


if __name__ == "__main__":
    exit_now(main())
