"""A capture as one USD file: its time-sampled points unpacked into one frame file per time sample.

A capture folder may hold ``frames.usd`` (``.usda``, ``.usdc``) instead of a
``frames/`` folder: the performance as exported from a DCC tool, every Mesh
prim's ``points`` sampled over time. Frame k is the k-th time code at which
any prim's points are sampled, read in world space like a USD target
(core/usd_io.py: every prim joined in one mesh, transforms applied at that
time), and written as binary PLY (exact: float64). The rest of the workflow
then sees an ordinary ``frames/`` folder, in the results
(``<results_dir>/<capture>/usd_frames/``), never in the capture folder.

    python -m stages.usd_capture --capture frames.usd --out-dir DIR
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stages.core.cli import exit_now, run_stage
from stages.core.mesh_io import Mesh, MeshError, MeshWriter
from stages.core.usd_io import read_usd, sample_names, time_samples


def unpack(capture: Path, out_dir: Path) -> list[Path]:
    """Write every time sample of the capture as ``<out_dir>/<name>.ply``; returns the files in order."""
    times = time_samples(capture)
    if not times:
        raise MeshError(f"{capture}: no Mesh prim has time-sampled points; a USD capture holds the frames as "
                        "time samples of its meshes' points")  # fmt: skip
    out_dir.mkdir(parents=True, exist_ok=True)
    writer, first, paths = None, None, []
    for name, time in zip(sample_names(len(times)), times, strict=True):
        mesh, _, _ = read_usd(capture, time)
        if first is None:
            first = Mesh(mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices)
            writer = MeshWriter(first, ".ply")
        elif mesh.n_vertices != first.n_vertices:
            raise MeshError(f"{capture}: time code {time:g} has {mesh.n_vertices} points, the first "
                            f"{first.n_vertices}; every frame must move the same vertices")  # fmt: skip
        paths.append(out_dir / f"{name}.ply")
        writer.write(mesh.vertices, paths[-1])
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.usd_capture", description=__doc__.split("\n")[0])
    parser.add_argument("--capture", required=True, type=Path, help="frames.usd(a|c): time-sampled points")
    parser.add_argument("--out-dir", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        paths = unpack(args.capture, args.out_dir)
        print(f"unpacked {len(paths)} frames of {args.capture} into {args.out_dir}", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(MeshError,))


if __name__ == "__main__":
    exit_now(main())
