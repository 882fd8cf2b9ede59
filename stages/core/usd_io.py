"""Characters in USD files: every Mesh prim read in world space as one mesh, and animated in place.

A USD asset holds a character as several ``Mesh`` prims (skin, eyes, teeth...),
each under its own transforms. ``read_usd`` joins them into one mesh in world
space (points, polygons, ``primvars:st``), faces named by their prim's path so
that every prim is a part of its own (core/parts.py). Results go back into the
prims' own local space: ``write_over`` writes a layer of ``over`` prims holding
only the time-sampled points and extents, to be put over the user's asset
(sublayer it above the asset, or reference the asset and sublayer this);
``write_animated_copy`` writes the whole asset with them, to open on its own.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.files import atomic_path
from stages.core.mesh_io import USD_SUFFIXES, Mesh, MeshError

__all__ = [
    "USD_SUFFIXES",
    "define_mesh",
    "flattened_copy",
    "prim_name",
    "read_usd",
    "sample_names",
    "time_samples",
    "write_animated_copy",
    "write_over",
]


@dataclass(frozen=True)
class PrimMesh:
    """One Mesh prim's share of the joined mesh."""

    path: str
    first: int  # its vertices are first .. first + count - 1 of the joined mesh
    count: int
    to_world: np.ndarray  # 4 x 4, column-vector convention: world = to_world @ [local, 1]


def mesh_prims(stage):
    from pxr import Usd, UsdGeom

    return [p for p in stage.Traverse(Usd.TraverseInstanceProxies()) if p.IsA(UsdGeom.Mesh) and p.IsActive()]


def open_stage(path: Path):
    from pxr import Usd

    if not path.is_file():
        raise MeshError(f"{path}: no such USD file")
    stage = Usd.Stage.Open(str(path))
    if stage is None:
        raise MeshError(f"{path}: cannot be opened as a USD stage")
    return stage


def read_usd(path: str | Path, time_code: float | None = None) -> tuple[Mesh, list[str], list[PrimMesh]]:
    """The joined mesh in world space, each face's prim path, and each prim's vertex range.

    ``time_code``: the points (and transforms) at that time sample; the default value otherwise."""
    from pxr import Usd, UsdGeom

    path = Path(path)
    stage = open_stage(path)
    time = Usd.TimeCode.Default() if time_code is None else Usd.TimeCode(time_code)
    vertices, counts, indices, uvs, names, prims = [], [], [], [], [], []
    has_uvs = True
    first = 0
    for prim in mesh_prims(stage):
        mesh = UsdGeom.Mesh(prim)
        points = np.asarray(mesh.GetPointsAttr().Get(time) or [], dtype=np.float64).reshape(-1, 3)
        face_counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get(time) or [], dtype=np.int64)
        face_indices = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(time) or [], dtype=np.int64)
        if len(points) == 0 or len(face_counts) == 0:
            continue
        if (
            (face_counts < 3).any()
            or face_counts.sum() != len(face_indices)
            or face_indices.max() >= len(points)
        ):
            raise MeshError(f"{path}: prim {prim.GetPath()} has malformed faces; export it again")
        # Gf matrices act on row vectors: world = [local, 1] @ M
        to_world = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(time), dtype=np.float64).T
        order = corner_order(face_counts, mesh.GetOrientationAttr().Get(time) == UsdGeom.Tokens.leftHanded)
        corner_uvs = prim_uvs(mesh, face_indices, len(points))
        has_uvs &= corner_uvs is not None
        vertices.append(points @ to_world[:3, :3].T + to_world[:3, 3])
        counts.append(face_counts)
        indices.append(face_indices[order] + first)
        uvs.append(None if corner_uvs is None else corner_uvs[order])
        names += [str(prim.GetPath())] * len(face_counts)
        prims.append(PrimMesh(str(prim.GetPath()), first, len(points), to_world))
        first += len(points)
    if not prims:
        raise MeshError(f"{path}: the stage holds no Mesh prim with faces")
    joined = Mesh(
        np.concatenate(vertices),
        np.concatenate(counts),
        np.concatenate(indices),
        np.concatenate(uvs) if has_uvs else None,
    )
    return joined, names, prims


def prim_name(text: str) -> str:
    """A valid USD prim name from any text (letters, digits, underscores; no leading digit)."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", text) or "mesh"
    return f"_{name}" if name[0].isdigit() else name


def define_mesh(stage, path, template: Mesh):
    """A ``Mesh`` prim of the template's polygons and face-varying UVs (``primvars:st``), no points yet.

    ``subdivisionScheme = "none"``: a result is the final surface, not a cage."""
    from pxr import Sdf, UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(template.face_vertex_counts.astype(np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(template.face_vertex_indices.astype(np.int32)))
    if template.corner_uvs is not None:
        uvs, index = np.unique(template.corner_uvs.astype(np.float32), axis=0, return_inverse=True)
        st = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
        )
        st.Set(Vt.Vec2fArray.FromNumpy(uvs))
        st.SetIndices(Vt.IntArray.FromNumpy(index.reshape(-1).astype(np.int32)))
    return mesh


def time_samples(path: str | Path) -> list[float]:
    """The time codes at which any Mesh prim's points are sampled (a capture's frames), in order."""
    stage = open_stage(Path(path))
    from pxr import UsdGeom

    times = set()
    for prim in mesh_prims(stage):
        times.update(UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples())
    return sorted(times)


def sample_names(count: int) -> list[str]:
    """The frame names of a USD capture's time samples, in time order (as names sort): f0000, f0001..."""
    return [f"f{k:04d}" for k in range(count)]


def corner_order(counts: np.ndarray, left_handed: bool) -> np.ndarray:
    """Corner order that makes every face right-handed (each left-handed face's corners reversed)."""
    order = np.arange(int(counts.sum()))
    if not left_handed:
        return order
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return np.concatenate([order[s : s + c][::-1] for s, c in zip(starts, counts, strict=True)])


def prim_uvs(mesh, face_indices: np.ndarray, n_points: int) -> np.ndarray | None:
    """``primvars:st`` per face corner, where it is faceVarying or per vertex; else None."""
    from pxr import UsdGeom

    primvar = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    if not primvar or not primvar.HasValue():
        return None
    values = np.asarray(primvar.ComputeFlattened(), dtype=np.float64).reshape(-1, 2)
    interpolation = primvar.GetInterpolation()
    if interpolation == UsdGeom.Tokens.faceVarying and len(values) == len(face_indices):
        return values
    if interpolation in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) and len(values) == n_points:
        return values[face_indices]
    return None


def local_points(prim: PrimMesh, world: np.ndarray) -> np.ndarray:
    """A prim's share of the joined world-space points, in the prim's own space."""
    own = world[prim.first : prim.first + prim.count]
    return (own - prim.to_world[:3, 3]) @ np.linalg.inv(prim.to_world[:3, :3]).T


def author_frames(stage, prims: list[PrimMesh], frames: np.ndarray, start: int, over: bool) -> None:
    """Time-sampled points and extents on each prim (``over`` prims in an empty layer)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    for prim in prims:
        usd_prim = stage.OverridePrim(Sdf.Path(prim.path)) if over else stage.GetPrimAtPath(prim.path)
        mesh = UsdGeom.Mesh(usd_prim)
        points_attr = mesh.CreatePointsAttr() if over else mesh.GetPointsAttr()
        extent_attr = mesh.CreateExtentAttr()
        for k, frame in enumerate(frames):
            time = Usd.TimeCode(start + k)
            local = local_points(prim, frame).astype(np.float32)
            points_attr.Set(Vt.Vec3fArray.FromNumpy(local), time)
            low, high = local.min(0), local.max(0)
            extent_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*low.tolist()), Gf.Vec3f(*high.tolist())]), time)
        if not over and mesh.GetNormalsAttr().HasAuthoredValue():
            mesh.GetNormalsAttr().Block()  # the neutral's normals would be wrong on every frame


def set_timing(stage, frames: int, fps: float, start: int) -> None:
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(start)
    stage.SetEndTimeCode(start + frames - 1)


def write_over(path: Path, asset: Path, frames: np.ndarray, fps: float = 30.0, start: int = 0) -> None:
    """A layer of ``over`` prims animating the asset's meshes: put it over the asset."""
    from pxr import Usd, UsdGeom

    _, _, prims = read_usd(asset)
    source = Usd.Stage.Open(str(asset))
    with atomic_path(path) as tmp:
        stage = Usd.Stage.CreateNew(str(tmp))
        UsdGeom.SetStageUpAxis(stage, UsdGeom.GetStageUpAxis(source))
        UsdGeom.SetStageMetersPerUnit(stage, UsdGeom.GetStageMetersPerUnit(source))
        set_timing(stage, len(frames), fps, start)
        if source.GetDefaultPrim():
            stage.GetRootLayer().defaultPrim = source.GetDefaultPrim().GetName()
        author_frames(stage, prims, frames, start, over=True)
        stage.GetRootLayer().Save()
        del stage


def flattened_copy(asset: Path, path: Path, meters_per_unit: float = 0.01, up_axis: str = "Y"):
    """The asset flattened into a new file at ``path``, opened: units and up axis are the asset's, or
    where it says none, the ones given."""
    from pxr import Usd, UsdGeom

    Usd.Stage.Open(str(asset)).Flatten().Export(str(path))
    stage = Usd.Stage.Open(str(path))
    if not UsdGeom.StageHasAuthoredMetersPerUnit(stage):
        UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    if not stage.HasAuthoredMetadata(UsdGeom.Tokens.upAxis):
        UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis.upper() == "Y" else UsdGeom.Tokens.z)
    return stage


def write_animated_copy(
    path: Path, asset: Path, frames: np.ndarray, fps: float = 30.0, meters_per_unit=0.01, up_axis="Y", start=0
) -> None:
    """The asset, flattened, with its meshes animated: opens on its own. Units and up axis are the
    asset's, or where it says none, the ones given."""

    _, _, prims = read_usd(asset)
    with atomic_path(path) as tmp:
        stage = flattened_copy(asset, tmp, meters_per_unit, up_axis)
        set_timing(stage, len(frames), fps, start)
        author_frames(stage, prims, frames, start, over=False)
        stage.GetRootLayer().Save()
        del stage
