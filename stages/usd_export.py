"""USD export: a result's frames as one time-sampled ``UsdGeomMesh`` in ``animation.usdc``.

Static topology (``faceVertexCounts``, ``faceVertexIndices``), time-sampled
``points``, ``extent`` and vertex ``normals``, the template's UVs as
face-varying ``primvars:st`` when it has them, ``subdivisionScheme = "none"``
(the result is the final surface, not a cage), and the stage metadata DCC
tools read: ``upAxis``, ``metersPerUnit``, ``timeCodesPerSecond`` and
``framesPerSecond`` (the capture's fps), ``startTimeCode``/``endTimeCode``,
and a default prim. Frame k (in name order) is time code ``start + k``.

    python -m stages.usd_export --template T.obj --points chunk0.npz [chunk1.npz ...] \\
        --out animation.usdc [--fps 30] [--meters-per-unit 0.01] [--up-axis Y] [--name result]

Each ``.npz`` holds ``names`` (frame names) and ``points`` (frames x V x 3),
as the transfer chunks write them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path
from stages.core.frames import read_named_points
from stages.core.mesh_io import USD_SUFFIXES, Mesh, MeshError, read_mesh
from stages.core.usd_io import define_mesh, prim_name, write_animated_copy, write_over
from stages.core.vtc import VertexNormals


def write_animation(
    path: Path,
    template: Mesh,
    frames: np.ndarray,
    fps: float = 30.0,
    meters_per_unit: float = 0.01,
    up_axis: str = "Y",
    name: str = "result",
    start: int = 0,
) -> None:
    """Write frames (F, V, 3) on the template's topology as a .usdc/.usda file, atomically."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    if frames.ndim != 3 or frames.shape[1:] != template.vertices.shape:
        raise ValueError(f"frames must be (F, {template.n_vertices}, 3), got {frames.shape}")
    with atomic_path(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis.upper() == "Y" else UsdGeom.Tokens.z)
        UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
        stage.SetTimeCodesPerSecond(float(fps))
        stage.SetFramesPerSecond(float(fps))
        stage.SetStartTimeCode(start)
        stage.SetEndTimeCode(start + len(frames) - 1)
        root = UsdGeom.Xform.Define(stage, Sdf.Path(f"/{prim_name(name)}"))
        stage.SetDefaultPrim(root.GetPrim())
        mesh = define_mesh(stage, root.GetPath().AppendChild("face"), template)
        points_attr = mesh.CreatePointsAttr()
        extent_attr = mesh.CreateExtentAttr()
        normals_attr = mesh.CreateNormalsAttr()
        mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
        normals = VertexNormals.of(template)
        for k, points in enumerate(frames):
            time = Usd.TimeCode(start + k)
            points32 = points.astype(np.float32)
            points_attr.Set(Vt.Vec3fArray.FromNumpy(points32), time)
            low, high = points32.min(0), points32.max(0)
            extent_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*low.tolist()), Gf.Vec3f(*high.tolist())]), time)
            normals_attr.Set(Vt.Vec3fArray.FromNumpy(normals(points).astype(np.float32)), time)
        stage.GetRootLayer().Save()
        del stage


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.usd_export", description=__doc__.split("\n")[0])
    parser.add_argument("--template", required=True, type=Path, help="mesh giving the topology and UVs")
    parser.add_argument("--points", required=True, nargs="+", type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--meters-per-unit", type=float, default=0.01)
    parser.add_argument("--up-axis", choices=["Y", "Z"], default="Y")
    parser.add_argument("--name", default="result")
    parser.add_argument(
        "--over", action="store_true", help="a USD template: write only overs of its prims' points"
    )

    def work(args: argparse.Namespace) -> None:
        _, frames = read_named_points(args.points)
        if args.template.suffix.lower() in USD_SUFFIXES:  # the asset's own prims, animated
            if args.over:
                write_over(args.out, args.template, frames, args.fps)
            else:
                units = (args.meters_per_unit, args.up_axis)
                write_animated_copy(args.out, args.template, frames, args.fps, *units)
        else:
            template = read_mesh(args.template)
            write_animation(
                args.out, template, frames, args.fps, args.meters_per_unit, args.up_axis, args.name
            )
        print(f"wrote {len(frames)} frames to {args.out}", file=sys.stderr)

    return run_stage(parser, argv, work, errors=(MeshError, ValueError))


if __name__ == "__main__":
    exit_now(main())
