"""Remesh a face to another topology (pymeshlab isotropic remeshing), for tests and evaluations.

A remeshed copy of a face is the same surface on different vertices and
faces: mapping onto it checks the whole correspondence chain without anything
being trivially identical.

    python -m stages.datasets.remesh --mesh M.obj --edge-fraction 0.8 [--quads] --out R.obj
        [--landmarks M_landmarks.json --out-landmarks R_landmarks.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.mesh_io import Mesh, MeshError, read_mesh, write_mesh


def mean_edge_length(mesh: Mesh) -> float:
    tris = mesh.triangles()
    edges = mesh.vertices[tris] - mesh.vertices[np.roll(tris, 1, axis=1)]
    return float(np.linalg.norm(edges, axis=2).mean())


def remesh(mesh: Mesh, edge_fraction: float = 0.8, quads: bool = False, iterations: int = 6) -> Mesh:
    """Isotropic remeshing to ``edge_fraction`` times the mean edge length; optionally quad-dominant."""
    import pymeshlab

    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(mesh.vertices, mesh.triangles().astype(np.int32)))
    target = pymeshlab.PureValue(edge_fraction * mean_edge_length(mesh))
    meshset.meshing_isotropic_explicit_remeshing(targetlen=target, iterations=iterations, featuredeg=60)
    if quads:
        meshset.meshing_tri_to_quad_by_smart_triangle_pairing()
    meshset.meshing_remove_unreferenced_vertices()
    out = meshset.current_mesh()
    polygons = out.polygonal_face_list()
    counts = np.array([len(p) for p in polygons], dtype=np.int64)
    return Mesh(
        np.array(out.vertex_matrix(), dtype=np.float64), counts, np.concatenate(polygons).astype(np.int64)
    )


def main(argv: list[str] | None = None) -> int:
    from stages.core.landmarks import LandmarkError, read_landmarks, snap_to_surface, write_landmarks

    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.remesh", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--mesh", required=True, type=Path)
    parser.add_argument("--edge-fraction", type=float, default=0.8)
    parser.add_argument("--quads", action="store_true")
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--landmarks", type=Path, help="landmarks to carry over onto the new surface")
    parser.add_argument("--out-landmarks", type=Path)

    def work(args: argparse.Namespace) -> None:
        new = remesh(read_mesh(args.mesh), args.edge_fraction, args.quads)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        write_mesh(new, args.out)
        if args.landmarks and args.out_landmarks:
            write_landmarks(
                snap_to_surface(new, read_landmarks(args.landmarks), str(args.landmarks)), args.out_landmarks
            )

    return run_stage(parser, argv, work, errors=(MeshError, LandmarkError))


if __name__ == "__main__":
    exit_now(main())
