"""Blendshape rigs: a capture's weights solved over its own shapes, and the USD rig that plays them.

The rig must be what a studio opens: usd-core's validators report nothing, UsdSkel
finds the blend shapes bound, Blender 4.2 makes one shape key per shape with our
offsets and, driven by the weights, evaluates our mixes.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stages.core.mesh_io import write_mesh
from stages.datasets.demo import DEMO_SHAPES, actor
from stages.rig_export import RigError, main, residual_points, rig_names, write_residual, write_rig
from stages.shape_weights import DependentShapesError, ShapeBasis

WEIGHTS = np.array([[0.1, 0.5, 0.0, 1.0], [1.0, 0.0, 0.3, 0.0], [0.5, 0.5, 0.5, 0.5], [0.0, 0.0, 0.0, 0.0]])


@pytest.fixture(scope="module")
def shape_set():
    """The demo actor's neutral and its four shapes (each expression at full weight)."""
    face = actor()
    return face.mesh, list(DEMO_SHAPES), np.stack([face.expression({n: 1.0}) for n in DEMO_SHAPES])


@pytest.fixture(scope="module")
def rig(tmp_path_factory, shape_set):
    mesh, names, shapes = shape_set
    folder = tmp_path_factory.mktemp("rig")
    write_mesh(mesh, folder / "target.obj")
    prims = write_rig(
        folder / "rig.usdc", folder / "target.obj", names, shapes, WEIGHTS, fps=24, name="broad"
    )
    return folder, prims


def size_of(vertices: np.ndarray) -> float:
    return float(np.linalg.norm(vertices.max(0) - vertices.min(0)))


def test_the_weights_of_a_mix_of_the_shapes_are_recovered(shape_set):
    mesh, names, shapes = shape_set
    basis = ShapeBasis.of(mesh.vertices, shapes, names)
    truth = np.random.default_rng(3).uniform(0, 1, (20, len(names)))
    weights, explained = basis.weights(basis.mix(truth))
    np.testing.assert_allclose(weights, truth, atol=1e-8)
    np.testing.assert_allclose(explained, 1.0, atol=1e-6)


def test_weights_stay_in_0_1_and_say_how_much_they_explain(shape_set):
    mesh, names, shapes = shape_set
    basis = ShapeBasis.of(mesh.vertices, shapes, names)
    beyond = basis.mix(
        np.array([[1.6, 0.0, 0.0, 0.0], [-0.5, 0.0, 0.0, 0.0]])
    )  # smile past full, and negative
    weights, explained = basis.weights(beyond)
    assert np.all((weights >= 0) & (weights <= 1))
    np.testing.assert_allclose(weights[0], [1.0, 0, 0, 0], atol=1e-9)
    # a smile at 1.6 is explained by a full smile: 1 - 0.6/1.6 of its motion; an inverse smile barely
    np.testing.assert_allclose(explained[0], 1 - 0.6 / 1.6, atol=1e-6)
    assert weights[1, 0] == 0 and explained[1] < 0.05
    still, still_explained = basis.weights(mesh.vertices[None])
    assert np.all(still == 0) and still_explained[0] == 1.0


def test_a_shape_the_others_make_is_named(shape_set):
    mesh, names, shapes = shape_set
    both = shapes[0] + shapes[1] - mesh.vertices  # smile and jaw open at once, as a shape of its own
    with pytest.raises(DependentShapesError, match="smile_jaw.*not independent|not independent"):
        ShapeBasis.of(mesh.vertices, np.concatenate([shapes, both[None]]), [*names, "smile_jaw"])
    with pytest.raises(DependentShapesError, match="'idle' does not move"):
        ShapeBasis.of(mesh.vertices, np.concatenate([shapes, mesh.vertices[None]]), [*names, "idle"])


def test_the_rig_is_valid_usd_and_usdskel_finds_every_shape_bound(rig, shape_set):
    from pxr import Usd, UsdGeom, UsdSkel, UsdValidation

    folder, _ = rig
    mesh, names, shapes = shape_set
    stage = Usd.Stage.Open(str(folder / "rig.usdc"))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in context.Validate(stage)] == []
    assert stage.GetDefaultPrim().GetPath() == "/broad" and stage.GetDefaultPrim().IsA(UsdSkel.Root)
    assert stage.GetTimeCodesPerSecond() == 24 and (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (
        0,
        3,
    )
    cache = UsdSkel.Cache()
    root = UsdSkel.Root(stage.GetDefaultPrim())
    cache.Populate(root, Usd.PrimDefaultPredicate)
    (binding,) = cache.ComputeSkelBindings(root, Usd.PrimDefaultPredicate)
    (query,) = binding.GetSkinningTargets()
    assert query.GetPrim().GetPath() == "/broad/face" and query.HasBlendShapes()
    assert list(query.GetBlendShapeOrder()) == names
    face = UsdGeom.Mesh(query.GetPrim())
    np.testing.assert_allclose(np.asarray(face.GetPointsAttr().Get()), mesh.vertices, atol=1e-6)
    assert UsdGeom.PrimvarsAPI(face).GetPrimvar("st").GetInterpolation() == "faceVarying"
    size = size_of(mesh.vertices)
    for k, target in enumerate(UsdSkel.BindingAPI(query.GetPrim()).GetBlendShapeTargetsRel().GetTargets()):
        shape = UsdSkel.BlendShape(stage.GetPrimAtPath(target))
        offsets = np.zeros_like(mesh.vertices)
        indices = shape.GetPointIndicesAttr().Get()
        moved = np.asarray(indices) if indices is not None else np.arange(mesh.n_vertices)
        offsets[moved] = np.asarray(shape.GetOffsetsAttr().Get())
        np.testing.assert_allclose(offsets, shapes[k] - mesh.vertices, atol=1e-6 * size)
        assert len(moved) < mesh.n_vertices  # each demo shape moves part of the face: pointIndices say which
    animation = UsdSkel.Animation(stage.GetPrimAtPath("/broad/Skeleton/Animation"))
    assert list(animation.GetBlendShapesAttr().Get()) == names
    for k, row in enumerate(WEIGHTS):
        np.testing.assert_allclose(np.asarray(animation.GetBlendShapeWeightsAttr().Get(k)), row, atol=1e-7)


BLENDER_RIG = """
import sys, json
import bpy
path, frames = sys.argv[1], json.loads(sys.argv[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
out = {}
for obj in scene.objects:
    if obj.type != "MESH":
        continue
    keys = obj.data.shape_keys
    entry = {"keys": {}, "frames": {}}
    for block in keys.key_blocks if keys else []:
        entry["keys"][block.name] = [p.co[:] for p in block.data]
    for k in frames:
        scene.frame_set(k)
        evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = evaluated.to_mesh()
        entry["frames"][k] = [v.co[:] for v in mesh.vertices]
        evaluated.to_mesh_clear()
    out[obj.name] = entry
print("RESULT" + json.dumps(out))
"""


def blender_import(path: Path, frames: list[int]) -> dict:
    """What Blender 4.2 makes of a rig: per mesh object, its shape keys and its evaluated mesh per frame."""
    # bpy bundles its own USD libraries, which clash with usd-core in one process: ask a fresh interpreter
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender 4.2 as a module) is not installed: pip install -e .[dev] on Python 3.11")
    run = subprocess.run(
        [sys.executable, "-c", BLENDER_RIG, str(path), json.dumps(frames)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.split("RESULT", 1)[1])


def assert_blender_plays(imported: dict, neutral, names, shapes, weights) -> None:
    """One shape key per shape, named as ours, with our offsets within 1e-5 of the face size; and at each
    frame, the evaluated mesh is the neutral plus the weighted shapes within 1e-4 of it."""
    assert list(imported["keys"]) == ["Basis", *names]
    size = size_of(neutral.vertices)
    basis = np.array(imported["keys"]["Basis"])
    for name, shape in zip(names, shapes, strict=True):
        offsets = np.array(imported["keys"][name]) - basis
        np.testing.assert_allclose(offsets, shape - neutral.vertices, atol=1e-5 * size)
    for k, frame in imported["frames"].items():
        mixed = neutral.vertices + np.einsum("k,kvd->vd", weights[int(k)], shapes - neutral.vertices)
        np.testing.assert_allclose(np.array(frame), mixed, atol=1e-4 * size)


def test_blender_makes_a_shape_key_per_shape_and_plays_the_weights(rig, shape_set):
    folder, _ = rig
    mesh, names, shapes = shape_set
    assert_blender_plays(blender_import(folder / "rig.usdc", [0, 1, 2])["face"], mesh, names, shapes, WEIGHTS)


def test_the_correction_layer_over_the_rig_plays_the_frames_exactly(rig, shape_set):
    from pxr import Usd, UsdGeom

    folder, prims = rig
    mesh, _, shapes = shape_set
    face = actor()
    frames = np.stack(
        [face.expression({"smile": w[0], "jaw_open": w[1], "brow_raise": w[2]}) for w in WEIGHTS]
    )
    points = residual_points(mesh.vertices, shapes, WEIGHTS, frames)
    write_residual(folder / "rig_residual.usdc", folder / "rig.usdc", prims, points, fps=24)
    stage = Usd.Stage.Open(str(folder / "rig_residual.usdc"))
    assert stage.GetDefaultPrim().GetPath() == "/broad"
    assert UsdGeom.GetStageMetersPerUnit(stage) == 0.01 and UsdGeom.GetStageUpAxis(stage) == "Y"
    played = UsdGeom.Mesh(stage.GetPrimAtPath("/broad/face")).GetPointsAttr()
    for k, row in enumerate(WEIGHTS):
        skinned = np.asarray(played.Get(k)) + np.einsum("k,kvd->vd", row, shapes - mesh.vertices)
        np.testing.assert_allclose(skinned, frames[k], atol=1e-5)
    # the rig on its own keeps the neutral: the correction is only in the layer over it
    alone = Usd.Stage.Open(str(folder / "rig.usdc"))
    assert not UsdGeom.Mesh(alone.GetPrimAtPath("/broad/face")).GetPointsAttr().ValueMightBeTimeVarying()


def test_the_name_map_renames_shapes_and_two_names_for_one_shape_are_an_error():
    assert rig_names(["jaw_open", "blink"], {"jaw_open": "jawOpen"}) == ["jawOpen", "blink"]
    with pytest.raises(RigError, match="'blink'"):
        rig_names(["jaw_open", "blink"], {"jaw_open": "blink"})


def test_the_cli_says_what_does_not_fit(tmp_path, shape_set, capsys):
    mesh, names, shapes = shape_set
    write_mesh(mesh, tmp_path / "target.obj")
    np.savez(tmp_path / "shapes.npz", names=np.array(names), points=shapes[:, :-1])
    code = main(["--template", str(tmp_path / "target.obj"), "--shapes", str(tmp_path / "shapes.npz"),
                 "--out", str(tmp_path / "rig.usdc")])  # fmt: skip
    assert code != 0 and "vertices" in capsys.readouterr().err
    assert not (tmp_path / "rig.usdc").exists()  # nothing half-written


def test_ict_shapes_onto_another_identity_make_a_rig_blender_reads(ict, tmp_path):
    """ICT FaceKit's 53 shapes of the ICT capture's actor, transferred onto another identity and rigged."""
    from stages.chain import correspond
    from stages.datasets.ict_capture import ACTOR, TARGETS, landmarks_of

    names = ict.expression_names
    actor = ict.vertices(identity=ACTOR)
    source = ict.face_region(actor)
    region = source.n_vertices
    shapes = np.stack([(actor + ict.delta(n))[:region] for n in names])
    identity = TARGETS["ict_b"]
    target = ict.face_region(ict.vertices(identity=identity))
    chain = correspond(source, landmarks_of(ict, source), target, landmarks_of(ict, target))
    moved = np.stack([chain.to_target_frame(p) for p in chain.retargeter(target).frames(list(shapes))])
    references = np.stack([(ict.vertices(identity=identity) + ict.delta(n))[:region] for n in names])
    distance = np.linalg.norm(moved - references, axis=2).mean(1)
    # the figures of benchmarks/bench_shapes.py: 0.018 cm mean, jawOpen worst at 0.088, which VTC gives
    # with a perfect correspondence too (0.089)
    assert distance.mean() < 0.025 and names[int(np.argmax(distance))] == "jawOpen" and distance.max() < 0.1
    write_mesh(target, tmp_path / "target.obj")
    truth = np.random.default_rng(0).uniform(0, 1, (3, len(names))) * (np.arange(len(names)) % 5 == 0)
    write_rig(tmp_path / "rig.usdc", tmp_path / "target.obj", names, moved, truth, name="ict_b")
    # ARKit names as they are
    assert_blender_plays(
        blender_import(tmp_path / "rig.usdc", [0, 1, 2])["face"], target, names, moved, truth
    )
