"""The USD rig: the target with its transferred shape set as UsdSkel blend shapes, driven by weights.

``rig.usdc`` holds the target mesh (its polygons and UVs, the neutral as its
points) and, per shape, one ``UsdSkel.BlendShape`` under the mesh: ``offsets``
(the shape minus the neutral, in the mesh's own space) and ``pointIndices``
where a shape moves only part of the mesh. The mesh is bound with
``UsdSkel.BindingAPI`` (``skel:blendShapes`` and ``skel:blendShapeTargets`` in
one order, ``skel:skeleton``) under a ``SkelRoot`` holding a joint-less
``Skeleton`` whose ``skel:animationSource`` is a ``SkelAnimation`` listing the
shapes in ``blendShapes``: Blender and other importers reach the weights only
through a bound skeleton and its animation.

With a capture's weights (stages/shape_weights.py) the animation's
``blendShapeWeights`` are time-sampled, one sample per frame, with the
capture's fps and ``startTimeCode``/``endTimeCode``. What the weights do not
explain of the transferred frames can go into ``rig_residual.usdc``: overs of
the meshes' points, time-sampled, so that the neutral plus that correction plus
the weighted shapes is the transferred frame. It sublayers ``rig.usdc``: open
``rig_residual.usdc`` to play the capture exactly, ``rig.usdc`` for the weights
alone.

A USD asset keeps its prims: the asset is flattened into the rig, the prim that
holds all its meshes becomes the ``SkelRoot``, and each mesh prim gets the
shapes that move it, offsets in that prim's space.

    python -m stages.rig_export --template T.obj|T.usd --shapes shapes.npz --out rig.usdc \\
        [--weights weights.json] [--frames chunk0.npz ...] [--residual-out rig_residual.usdc] \\
        [--names '{"jaw_open": "jawOpen"}'] [--fps 30] [--meters-per-unit 0.01] [--up-axis Y] [--name T]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path
from stages.core.frames import read_named_points
from stages.core.mesh_io import USD_SUFFIXES, Mesh, MeshError, read_mesh
from stages.core.usd_io import (
    PrimMesh,
    author_frames,
    define_mesh,
    flattened_copy,
    prim_name,
    read_usd,
    set_timing,
)

STILL = 1e-7  # a vertex a shape moves less than this share of the mesh's size is left out of its pointIndices


class RigError(ValueError):
    """Shapes, weights and frames that do not fit together; the message says which."""


def rig_names(stems: list[str], name_map: dict[str, str]) -> list[str]:
    """Each shape's name in the rig: the file stem, or what the name map makes of it."""
    names = [name_map.get(stem, stem) for stem in stems]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise RigError(f"shape names: several shapes are named {twice[0]!r} in the rig; check the name map")
    return names


def unique_prim_names(names: list[str]) -> list[str]:
    """Valid, distinct prim names for the shapes (the names themselves stay as they are in the tokens)."""
    used, out = set(), []
    for name in names:
        base = candidate = prim_name(name)
        k = 1
        while candidate in used:
            candidate, k = f"{base}_{k}", k + 1
        used.add(candidate)
        out.append(candidate)
    return out


def skel_root_path(stage, prims: list[PrimMesh]):
    """The prim holding every mesh (a mesh's parent where there is one mesh), to become the SkelRoot."""
    from pxr import Sdf, UsdGeom

    common = Sdf.Path(prims[0].path)
    for prim in prims[1:]:
        common = common.GetCommonPrefix(Sdf.Path(prim.path))
    if stage.GetPrimAtPath(common).IsA(UsdGeom.Gprim):
        common = common.GetParentPath()
    if common == Sdf.Path.absoluteRootPath:
        raise RigError(
            "the asset's meshes share no root prim; put them under one prim (an Xform) so that the rig "
            "can hold them in one SkelRoot"
        )
    return common


def free_child(stage, parent, name: str):
    path = parent.AppendChild(name)
    k = 1
    while stage.GetPrimAtPath(path):
        path, k = parent.AppendChild(f"{name}_{k}"), k + 1
    return path


def bind_shapes(
    stage, prim: PrimMesh, names, prim_names, offsets_world, skeleton_path, tolerance
) -> list[int]:
    """One BlendShape per shape that moves this prim, bound in one order; returns those shapes' indices."""
    from pxr import Sdf, UsdSkel, Vt

    linear = np.linalg.inv(prim.to_world[:3, :3])
    mesh_path = Sdf.Path(prim.path)
    bound, targets = [], []
    for k, world in enumerate(offsets_world):
        own = world[prim.first : prim.first + prim.count] @ linear.T  # offsets: no translation
        moved = np.flatnonzero(np.linalg.norm(own, axis=1) > tolerance)
        if len(moved) == 0:
            continue
        shape = UsdSkel.BlendShape.Define(stage, mesh_path.AppendChild(prim_names[k]))
        if len(moved) < prim.count:
            shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(own[moved].astype(np.float32)))
            shape.CreatePointIndicesAttr(Vt.IntArray.FromNumpy(moved.astype(np.int32)))
        else:
            shape.CreateOffsetsAttr(Vt.Vec3fArray.FromNumpy(own.astype(np.float32)))
        bound.append(k)
        targets.append(shape.GetPath())
    if bound:
        binding = UsdSkel.BindingAPI.Apply(stage.GetPrimAtPath(mesh_path))
        binding.CreateSkeletonRel().SetTargets([skeleton_path])
        binding.CreateBlendShapesAttr(Vt.TokenArray([names[k] for k in bound]))
        binding.CreateBlendShapeTargetsRel().SetTargets(targets)
    return bound


def template_prims(template: Path, name: str) -> tuple[Mesh, list[PrimMesh]]:
    """The template's mesh (world space) and the rig's mesh prims: a USD asset's own, else one face."""
    if template.suffix.lower() in USD_SUFFIXES:
        mesh, _, prims = read_usd(template)
        return mesh, prims
    mesh = read_mesh(template)
    return mesh, [PrimMesh(f"/{prim_name(name)}/face", 0, mesh.n_vertices, np.eye(4))]


def rig_stage(tmp: Path, template: Path, name: str, meters_per_unit: float, up_axis: str):
    """A new stage holding the template's meshes (the neutral), and the prims they are."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    mesh, prims = template_prims(template, name)
    if template.suffix.lower() in USD_SUFFIXES:  # the asset's own prims
        stage = flattened_copy(template, tmp, meters_per_unit, up_axis)
        return stage, mesh, prims
    stage = Usd.Stage.CreateNew(str(tmp))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis.upper() == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    face_path = Sdf.Path(prims[0].path)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, face_path.GetParentPath()).GetPrim())
    face = define_mesh(stage, face_path, mesh)
    face.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(mesh.vertices.astype(np.float32)))
    low, high = mesh.vertices.min(0), mesh.vertices.max(0)
    face.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*low.tolist()), Gf.Vec3f(*high.tolist())]))
    return stage, mesh, prims


def write_rig(
    path: Path,
    template: Path,
    names: list[str],
    shapes: np.ndarray,
    weights: np.ndarray | None = None,
    fps: float = 30.0,
    meters_per_unit: float = 0.01,
    up_axis: str = "Y",
    name: str = "result",
    start: int = 0,
) -> list[PrimMesh]:
    """Write the rig of ``shapes`` (K, V, 3; world space, the template's vertex order), atomically.

    ``weights`` (F, K): one time sample per frame. Returns the rig's mesh prims."""
    from pxr import Usd, UsdSkel, Vt

    with atomic_path(path) as tmp:
        stage, neutral, prims = rig_stage(tmp, template, name, meters_per_unit, up_axis)
        if shapes.shape[1:] != neutral.vertices.shape:
            raise RigError(f"the shapes have {shapes.shape[1]} vertices, the template {neutral.n_vertices}")
        root_path = skel_root_path(stage, prims)
        stage.GetPrimAtPath(root_path).SetTypeName("SkelRoot")
        skeleton = UsdSkel.Skeleton.Define(stage, free_child(stage, root_path, "Skeleton"))
        skeleton.CreateJointsAttr(Vt.TokenArray())  # joint-less: the skeleton carries the weights alone
        animation = UsdSkel.Animation.Define(stage, skeleton.GetPath().AppendChild("Animation"))
        animation.CreateBlendShapesAttr(Vt.TokenArray(names))
        weights_attr = animation.CreateBlendShapeWeightsAttr(
            Vt.FloatArray.FromNumpy(np.zeros(len(names), np.float32))
        )
        UsdSkel.BindingAPI.Apply(skeleton.GetPrim()).CreateAnimationSourceRel().SetTargets(
            [animation.GetPath()]
        )
        size = float(np.linalg.norm(neutral.vertices.max(0) - neutral.vertices.min(0)))
        offsets = shapes - neutral.vertices
        prim_names = unique_prim_names(names)
        for prim in prims:
            bind_shapes(stage, prim, names, prim_names, offsets, skeleton.GetPath(), STILL * size)
        if weights is not None:
            if weights.ndim != 2 or weights.shape[1] != len(names):
                raise RigError(f"weights for {weights.shape[-1]} shapes, the rig has {len(names)}")
            set_timing(stage, len(weights), fps, start)
            for k, row in enumerate(weights):
                weights_attr.Set(Vt.FloatArray.FromNumpy(row.astype(np.float32)), Usd.TimeCode(start + k))
        if not stage.GetDefaultPrim():
            stage.SetDefaultPrim(stage.GetPrimAtPath(root_path.GetPrefixes()[0]))
        stage.GetRootLayer().Save()
        del stage
    return prims


def residual_points(neutral: np.ndarray, shapes: np.ndarray, weights: np.ndarray, frames: np.ndarray):
    """Per frame, the neutral plus what the weighted shapes miss of the frame: (F, V, 3)."""
    offsets = (shapes - neutral).reshape(len(shapes), -1)
    mixed = (weights @ offsets).reshape(frames.shape)
    return frames - mixed


def write_residual(
    path: Path, rig: Path, prims: list[PrimMesh], points: np.ndarray, fps: float = 30.0, start: int = 0
) -> None:
    """Overs of the rig's mesh points, one sample per frame; the layer sublayers the rig."""
    from pxr import Usd, UsdGeom

    source = Usd.Stage.Open(str(rig))
    with atomic_path(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(source))
        UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(source))
        # relative to where the residual will be, so that the two files move together
        stage.GetRootLayer().subLayerPaths.append(os.path.relpath(rig, path.parent))
        set_timing(stage, len(points), fps, start)
        stage.GetRootLayer().defaultPrim = source.GetDefaultPrim().GetName()
        author_frames(stage, prims, points, start, over=True)
        stage.GetRootLayer().Save()
        del stage


def read_weights(path: Path, shape_stems: list[str]) -> tuple[list[str], np.ndarray]:
    """Frame names and weights (F, K) in the order of ``shape_stems``."""
    data = json.loads(path.read_text())
    if sorted(data["shapes"]) != sorted(shape_stems):
        raise RigError(f"{path}: weights for the shapes {data['shapes']}, the rig has {shape_stems}")
    column = [data["shapes"].index(stem) for stem in shape_stems]
    return list(data["frames"]), np.asarray(data["weights"], dtype=np.float64).reshape(-1, len(column))[
        :, column
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.rig_export", description=__doc__.split("\n")[0])
    parser.add_argument("--template", required=True, type=Path, help="the target: its mesh and UVs")
    parser.add_argument("--shapes", required=True, nargs="+", type=Path, help="the transferred shapes (.npz)")
    parser.add_argument("--out", type=Path, help="rig.usdc (or .usda) to write")
    parser.add_argument("--rig", type=Path, help="the rig that --residual-out sublayers (default: --out)")
    parser.add_argument("--weights", type=Path, help="the capture's weights (stages/shape_weights.py)")
    parser.add_argument("--frames", nargs="*", type=Path, default=[], help="the transferred frames (.npz)")
    parser.add_argument("--residual-out", type=Path, help="rig_residual.usdc (needs --weights and --frames)")
    parser.add_argument("--names", default="{}", help="JSON: shape file stem -> name in the rig")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--meters-per-unit", type=float, default=0.01)
    parser.add_argument("--up-axis", choices=["Y", "Z"], default="Y")
    parser.add_argument("--name", default="result", help="the root prim's name (a mesh template)")

    def work(args: argparse.Namespace) -> None:
        stems, shapes = read_named_points(args.shapes)
        names = rig_names(stems, json.loads(args.names))
        weights = frame_names = None
        if args.weights:
            frame_names, weights = read_weights(args.weights, stems)
        units = (args.fps, args.meters_per_unit, args.up_axis, args.name)
        if args.out:
            write_rig(args.out, args.template, names, shapes, weights, *units)
            print(f"wrote {len(names)} blend shapes to {args.out}", file=sys.stderr)
        if args.residual_out:
            rig = args.rig or args.out
            if weights is None or not args.frames or rig is None:
                raise RigError("--residual-out needs --weights, --frames and the rig (--out or --rig)")
            made, frames = read_named_points(args.frames)  # frames too are named arrays of points
            if made != sorted(frame_names):
                raise RigError("the transferred frames are not the frames the weights were solved for")
            order = [made.index(f) for f in frame_names]
            neutral, prims = template_prims(args.template, args.name)
            points = residual_points(neutral.vertices, shapes, weights, frames[order])
            write_residual(args.residual_out, rig, prims, points, args.fps)
            print(
                f"wrote the correction of {len(frame_names)} frames to {args.residual_out}", file=sys.stderr
            )

    return run_stage(parser, argv, work, errors=(MeshError, RigError, KeyError))


if __name__ == "__main__":
    exit_now(main())
