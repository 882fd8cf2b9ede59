"""A character as a USD asset of several Mesh prims: read in world space, parts by prim, and the results
written back onto the same prims (an animated copy, and a layer of overs for the user's own asset)."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stages.core.landmarks import read_landmarks, write_landmarks
from stages.core.mesh_io import Mesh, read_mesh
from stages.datasets.demo import DEMO_SHAPES, write_demo
from tests.meshes import uv_sphere
from tests.workflow_runs import DEMO_CONFIG, N_FRAMES, snakemake

OFFSET = np.array([0.0, 0.5, -0.25])  # the character's Xform: its meshes' points are local to it
FRAMES = 4


def define_mesh(stage, path: str, mesh: Mesh, local: np.ndarray, uvs: bool):
    from pxr import Sdf, UsdGeom, Vt

    prim = UsdGeom.Mesh.Define(stage, path)
    prim.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(local.astype(np.float32)))
    prim.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_counts.astype(np.int32)))
    prim.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(mesh.face_vertex_indices.astype(np.int32)))
    prim.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    if uvs and mesh.corner_uvs is not None:
        st = UsdGeom.PrimvarsAPI(prim).CreatePrimvar(
            "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.faceVarying
        )
        st.Set(Vt.Vec2fArray.FromNumpy(mesh.corner_uvs.astype(np.float32)))
    return prim


@pytest.fixture(scope="module")
def usd_run(tmp_path_factory):
    """The demo actor onto the demo's `broad` person as a USD asset: its face and a left eyeball."""
    from pxr import Gf, Usd, UsdGeom

    work = tmp_path_factory.mktemp("usd")
    write_demo(work / "in", n_frames=FRAMES)
    broad = read_mesh(work / "in" / "targets" / "broad" / "neutral.obj")
    landmarks = read_landmarks(work / "in" / "targets" / "broad" / "landmarks.json")
    eye_centre = landmarks.points[42:48].mean(0) - np.array([0.0, 0.0, 1.2])  # behind the left lids
    eye = uv_sphere(16, 9, radius=0.7)
    eye = eye.with_vertices(eye.vertices + eye_centre)
    folder = work / "in" / "targets" / "broad_usd"
    folder.mkdir()
    stage = Usd.Stage.CreateNew(str(folder / "neutral.usda"))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/character")
    root.AddTranslateOp().Set(Gf.Vec3d(*OFFSET.tolist()))
    stage.SetDefaultPrim(root.GetPrim())
    define_mesh(stage, "/character/face", broad, broad.vertices, uvs=True)
    define_mesh(stage, "/character/eye_left", eye, eye.vertices, uvs=False)
    stage.GetRootLayer().Save()
    # the asset's meshes sit at the Xform's offset: so do the landmarks, in world space
    write_landmarks(landmarks.mapped(lambda p: p + OFFSET), folder / "landmarks.json")
    for name in ("broad", "narrow"):
        for path in sorted((work / "in" / "targets" / name).iterdir()):
            path.unlink()
        (work / "in" / "targets" / name).rmdir()
    asset_before = (folder / "neutral.usda").read_bytes()
    config = ["inputs=folders", "captures_dir=in/captures", "targets_dir=in/targets"]
    run = snakemake(work, config=config + ["pairs=[{capture: actor, target: broad_usd}]", "pictures=false"])
    assert run.returncode == 0, run.stderr[-3000:]
    assert (folder / "neutral.usda").read_bytes() == asset_before  # the asset is only read
    return work, broad, eye


def test_every_prim_is_a_part_with_its_role(usd_run):
    work, broad, eye = usd_run
    parts = json.loads((work / "results" / "targets" / "broad_usd" / "parts.json").read_text())["parts"]
    assert [(p["name"], p["role"]) for p in parts] == [
        ("/character/face", "skin"),
        ("/character/eye_left", "eyeball"),
    ]
    assert parts[1]["vertices"] == [[broad.n_vertices, broad.n_vertices + eye.n_vertices - 1]]


def frame_points(work: Path) -> list[np.ndarray]:
    pair = work / "results" / "actor" / "broad_usd"
    return [read_mesh(pair / "frames" / f"f{k:04d}.obj").vertices for k in range(FRAMES)]


def test_the_animated_copy_keeps_the_prims_and_their_uvs_and_plays_the_frames(usd_run):
    from pxr import Usd, UsdGeom, UsdValidation

    work, broad, eye = usd_run
    stage = Usd.Stage.Open(str(work / "results" / "actor" / "broad_usd" / "animation.usdc"))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in context.Validate(stage)] == []
    meshes = [str(p.GetPath()) for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert meshes == ["/character/face", "/character/eye_left"]
    face, eyeball = (UsdGeom.Mesh(stage.GetPrimAtPath(p)) for p in meshes)
    assert UsdGeom.PrimvarsAPI(face).GetPrimvar("st").GetInterpolation() == "faceVarying"
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, FRAMES - 1)
    for k, expected in enumerate(frame_points(work)):
        # the prims' own (local) points: the frame less the character's offset
        np.testing.assert_allclose(
            np.asarray(face.GetPointsAttr().Get(k)), expected[: broad.n_vertices] - OFFSET, atol=1e-5
        )
        np.testing.assert_allclose(
            np.asarray(eyeball.GetPointsAttr().Get(k)), expected[broad.n_vertices :] - OFFSET, atol=1e-5
        )
        # an eyeball moves with the skull, which a face capture keeps still
        np.testing.assert_allclose(expected[broad.n_vertices :], eye.vertices + OFFSET, atol=1e-5)


def test_the_over_layer_animates_the_users_own_asset(usd_run):
    from pxr import Sdf, Usd, UsdGeom, UsdValidation

    work, broad, _ = usd_run
    pair = work / "results" / "actor" / "broad_usd"
    shot = Sdf.Layer.CreateNew(str(work / "shot.usda"))
    shot.subLayerPaths.append(str(pair / "animation_over.usdc"))  # the overs above the asset
    shot.subLayerPaths.append(str(work / "in" / "targets" / "broad_usd" / "neutral.usda"))
    shot.Save()
    shot_stage = Usd.Stage.Open(shot)
    UsdGeom.SetStageMetersPerUnit(shot_stage, 0.01)  # the shot's own settings, as its author sets them
    UsdGeom.SetStageUpAxis(shot_stage, UsdGeom.Tokens.y)
    shot_stage.GetRootLayer().defaultPrim = "character"
    shot_stage.SetTimeCodesPerSecond(30)  # the capture's rate: at another, USD rescales the overs' times
    shot_stage.GetRootLayer().Save()
    stage = Usd.Stage.Open(str(work / "shot.usda"))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in context.Validate(stage)] == []
    face = UsdGeom.Mesh(stage.GetPrimAtPath("/character/face"))
    assert UsdGeom.PrimvarsAPI(face).GetPrimvar("st")  # the asset's own, untouched
    for k, expected in enumerate(frame_points(work)):
        world = np.asarray(face.GetPointsAttr().Get(k)) + OFFSET
        np.testing.assert_allclose(world, expected[: broad.n_vertices], atol=1e-5)


def test_the_rig_of_a_usd_asset_keeps_its_prims_and_binds_the_shapes_that_move_them(usd_run):
    from pxr import Usd, UsdGeom, UsdSkel, UsdValidation

    work, broad, _ = usd_run
    pair = work / "results" / "actor" / "broad_usd"
    stage = Usd.Stage.Open(str(pair / "rig.usdc"))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in context.Validate(stage)] == []
    root = stage.GetPrimAtPath("/character")
    assert root.IsA(UsdSkel.Root) and stage.GetDefaultPrim() == root  # the asset's own root, now a SkelRoot
    face, eyeball = stage.GetPrimAtPath("/character/face"), stage.GetPrimAtPath("/character/eye_left")
    assert UsdGeom.PrimvarsAPI(UsdGeom.Mesh(face)).GetPrimvar("st")  # the asset's UVs kept
    names = list(UsdSkel.BindingAPI(face).GetBlendShapesAttr().Get())
    assert names == sorted(DEMO_SHAPES)
    # the eyeball moves with the skull, still in a face capture: no shape moves it, none is bound to it
    assert not eyeball.HasAPI(UsdSkel.BindingAPI)
    local = np.asarray(UsdGeom.Mesh(face).GetPointsAttr().Get())
    for target in UsdSkel.BindingAPI(face).GetBlendShapeTargetsRel().GetTargets():
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        offsets = np.zeros_like(local)
        indices = shape.GetPointIndicesAttr().Get()
        offsets[np.arange(len(local)) if indices is None else np.asarray(indices)] = (
            shape.GetOffsetsAttr().Get()
        )
        expected = read_mesh(pair / "shapes" / f"{target.name}.obj").vertices[: broad.n_vertices]
        np.testing.assert_allclose(local + offsets + OFFSET, expected, atol=1e-5)  # local to the Xform


BLENDER_CHECK = """
import sys, json
import bpy
path, frames = sys.argv[1], json.loads(sys.argv[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
out = {}
for k in frames:
    scene.frame_set(k)
    for obj in (o for o in scene.objects if o.type == "MESH"):
        evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = evaluated.to_mesh()
        out.setdefault(obj.name, {})[k] = [(obj.matrix_world @ v.co)[:] for v in mesh.vertices]
        evaluated.to_mesh_clear()
print("RESULT" + json.dumps(out))
"""


def test_blender_plays_every_prim(usd_run):
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender 4.2 as a module) is not installed: pip install -e .[dev] on Python 3.11")
    work, broad, _ = usd_run
    path = work / "results" / "actor" / "broad_usd" / "animation.usdc"
    frames = [0, FRAMES - 1]
    run = subprocess.run([sys.executable, "-c", BLENDER_CHECK, str(path), json.dumps(frames)],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    played = json.loads(run.stdout.split("RESULT", 1)[1])
    assert sorted(played) == ["eye_left", "face"]
    expected = frame_points(work)
    for k in frames:
        for name, part in (("face", slice(0, broad.n_vertices)), ("eye_left", slice(broad.n_vertices, None))):
            # Blender stands our Y-up world up in its Z-up one: (x, y, z) -> (x, -z, y)
            blender = expected[k][part][:, [0, 2, 1]] * [1, -1, 1]
            np.testing.assert_allclose(np.array(played[name][str(k)]), blender, atol=1e-4)


def test_a_capture_as_one_usd_file_of_time_samples_gives_the_frames_a_folder_gives(finished_run, tmp_path):
    """The demo actor's performance as frames/*.obj (the session's finished run, conftest.py) and as
    frames.usda (one Mesh prim, time-sampled points under a translated Xform): the same results, and the
    capture folder only read."""
    from pxr import Gf, Usd, UsdGeom, Vt

    actor = finished_run / "in" / "captures" / "actor"  # only read
    usd_actor = tmp_path / "in" / "captures" / "actor_usd"
    usd_actor.mkdir(parents=True)
    for name in ("neutral.obj", "landmarks.json"):
        (usd_actor / name).write_bytes((actor / name).read_bytes())
    shutil.copytree(finished_run / "in" / "targets" / "broad", tmp_path / "in" / "targets" / "broad")
    neutral = read_mesh(actor / "neutral.obj")
    stage = Usd.Stage.CreateNew(str(usd_actor / "frames.usda"))
    root = UsdGeom.Xform.Define(stage, "/performance")
    root.AddTranslateOp().Set(Gf.Vec3d(*OFFSET.tolist()))
    mesh = define_mesh(stage, "/performance/face", neutral, neutral.vertices, uvs=False)
    frames = sorted((actor / "frames").iterdir())
    for k, frame in enumerate(frames):  # time codes 1001.. as a DCC's shot would have them
        points = read_mesh(frame).vertices - OFFSET
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(points.astype(np.float32)), Usd.TimeCode(1001 + k))
    stage.GetRootLayer().Save()
    before = {p: p.read_bytes() for p in usd_actor.iterdir()}
    config = DEMO_CONFIG + ["pictures=false", "pairs=[{capture: actor_usd, target: broad}]"]
    run = snakemake(tmp_path, config=config)
    assert run.returncode == 0, run.stderr[-3000:]
    assert {p: p.read_bytes() for p in usd_actor.iterdir()} == before  # only read
    unpacked = sorted(p.name for p in (tmp_path / "results" / "actor_usd" / "usd_frames").glob("*.ply"))
    assert unpacked == [f"f{k:04d}.ply" for k in range(N_FRAMES)]
    for k, frame in enumerate(frames):
        # float32 points in the USD file: the frames agree to float32's precision
        np.testing.assert_allclose(
            read_mesh(tmp_path / "results" / "actor_usd" / "broad" / "frames" / f"f{k:04d}.obj").vertices,
            read_mesh(finished_run / "results" / "actor" / "broad" / "frames" / frame.name).vertices,
            atol=1e-4,
        )
    again = snakemake(tmp_path, "--dry-run", config=config)
    assert "Nothing to be done" in again.stdout + again.stderr
