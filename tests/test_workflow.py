"""The workflow as users run it: results on disk, reruns of only what changed, clear config errors, USD."""

from __future__ import annotations

import importlib.util
import json
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from stages.core.image_io import read_image
from stages.core.mesh_io import read_mesh, write_mesh
from stages.datasets.demo import DEMO_SHAPES, write_demo
from tests.workflow_runs import DEMO_CONFIG, FRAMES_PER_JOB, N_FRAMES
from tests.workflow_runs import snakemake as run_workflow

PICTURED = ["f0001", "f0003", "f0004"]  # picture_frames auto: a quarter, half, three quarters in
CONFIG = DEMO_CONFIG


def snakemake(workdir: Path, *args: str, config: list[str] = CONFIG) -> subprocess.CompletedProcess:
    return run_workflow(workdir, *args, config=config)


def dry_run(workdir: Path, config: list[str] = CONFIG) -> str:
    run = snakemake(workdir, "--dry-run", config=config)
    assert run.returncode == 0, run.stderr + run.stdout
    return run.stdout + run.stderr


class Plan:
    """What one dry run plans: the job count per rule (``counts``, empty when nothing is to be done)
    and each job's wildcards per rule (``jobs``). One dry run costs some 3 s: a test plans once."""

    def __init__(self, workdir: Path, config: list[str] = CONFIG):
        text = dry_run(workdir, config)
        self.counts, self.jobs = {}, {}
        if "Nothing to be done" in text:
            return
        table = text.split("Job stats:")[1].split("total")[0]
        self.counts = {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M)}
        for block in re.split(r"\n\s*(?:local)?rule ", text)[1:]:
            name, _, body = block.partition(":")
            wildcards = re.search(r"^\s*wildcards: (.*)$", body, re.M)
            if wildcards:
                found = dict(item.split("=", 1) for item in wildcards[1].split(", "))
                self.jobs.setdefault(name, []).append(found)

    def of(self, rule: str) -> list[dict[str, str]]:
        """The wildcards of every job of ``rule``."""
        return self.jobs.get(rule, [])


def planned_jobs(workdir: Path) -> dict[str, int]:
    """Rule -> job count that a dry run plans (empty when nothing is to be done)."""
    return Plan(workdir).counts


def test_a_finished_run_says_what_it_made_and_how_to_open_it(finished_run):
    said = (finished_run / "run.log").read_text()
    made = said[said.index("Made:") :].splitlines()
    assert "  results/actor/broad/animation.usdc" in made
    assert f"  results/actor/broad/frames/ ({N_FRAMES} frames)" in made
    assert "  results/evaluation.md" in made
    assert any(line.startswith("Open a .usdc in Blender") for line in made)
    named = [line for line in made[1:] if line.startswith("  ")]
    assert len(named) >= 10
    for line in named:  # every path it names is there
        assert (finished_run / line.strip().split(" (")[0]).exists(), line


def test_results_and_every_intermediate_are_on_disk(finished_run):
    for target, suffix in [("broad", ".obj"), ("narrow", ".ply")]:
        pair = finished_run / "results" / "actor" / target
        for name in ["animation.usdc", "alignment.json", "target_aligned.obj", "mesh_image.exr",
                     "mesh_image_coverage.png", "correspondence.npz", "landmarks/target_aligned.json",
                     "cylindrical/target.obj", "topology/source_reduced.obj",
                     "topology/target_resampled.obj"]:  # fmt: skip
            assert (pair / name).is_file(), name
        for name in ["landmarks.json", "landmarks.png", "parts.json", "cylindrical/source.obj",
                     "cylindrical/frame.json", "checks/chunk_000.json"]:  # fmt: skip
            assert (pair.parent / name).is_file(), name  # the capture's own, shared by its pairs
        shared = finished_run / "results" / "targets" / target
        for name in ["landmarks.json", "landmarks.png", "parts.json", "checked.json"]:
            assert (shared / name).is_file(), name  # the target's own, shared by its pairs
        parts = json.loads((shared / "parts.json").read_text())["parts"]
        assert [p["role"] for p in parts] == ["skin"]  # the demo's people are one skin each
        target_mesh = read_mesh(finished_run / "in" / "targets" / target / f"neutral{suffix}")
        frames = sorted((pair / "frames").glob("[!.]*"))
        assert [f.name for f in frames] == [f"f{k:04d}{suffix}" for k in range(N_FRAMES)]
        for frame in frames:
            assert read_mesh(frame).same_topology(target_mesh)  # the target's own mesh


def test_photos_pair_with_photos_and_results_have_the_targets_size(finished_run):
    pair = finished_run / "results" / "actor_photos" / "broad_photo"
    target, _ = read_image(finished_run / "in" / "targets" / "broad_photo" / "neutral.png")
    frames = sorted((pair / "frames").glob("[!.]*"))
    assert [f.name for f in frames] == ["p0000.png", "p0001.png", "p0002.png"]
    for frame in frames:
        assert read_image(frame)[0].shape == target.shape
    assert not (finished_run / "results" / "actor_photos" / "broad").exists()  # no 2D capture onto a mesh
    assert not (finished_run / "results" / "actor" / "broad_photo").exists()


def test_every_result_is_scored_and_pictured(finished_run):
    from stages.core.image_io import read_image

    for target in ("broad", "narrow", "broad_photo"):
        capture = "actor_photos" if target == "broad_photo" else "actor"
        pair = finished_run / "results" / capture / target
        document = json.loads((pair / "metrics.json").read_text())
        assert document["method"] == "vtc" and len(document["frames"]) == (
            3 if capture == "actor_photos" else N_FRAMES
        )
        assert (pair / "metrics.csv").read_text().count("\n") == len(document["frames"]) + 1
        sheets = sorted(p.name for p in (pair / "sheets").iterdir())
        assert sheets == (
            [f"p000{k}.png" for k in range(3)]
            if capture == "actor_photos"
            else [f"{f}.png" for f in PICTURED]
        )
        sheet = read_image(pair / "sheets" / sheets[0])[0]
        assert sheet.shape[1] > 3 * sheet.shape[0] and sheet.std() > 0.05  # four pictures side by side
    summary = json.loads((finished_run / "results" / "actor" / "broad" / "metrics.json").read_text())[
        "summary"
    ]
    assert summary["flipped_faces"] == 0 and summary["collapsed_faces"] == 0
    pictures = finished_run / "results" / "actor" / "broad" / "pictures"  # Snakemake's marker aside
    views = sorted(p.name for p in pictures.iterdir() if p.name != ".snakemake_timestamp")
    assert views == sorted(f"{f}_{v}.png" for f in PICTURED for v in ("front", "three_quarter"))
    table = (finished_run / "results" / "evaluation.md").read_text().splitlines()
    assert [line.split(" | ")[:4] for line in table[2:]] == [
        ["| actor", "broad", "vtc", "frames"], ["| actor", "broad", "vtc", "shapes"],
        ["| actor", "narrow", "vtc", "frames"], ["| actor", "narrow", "vtc", "shapes"],
        ["| actor_photos", "broad_photo", "vtc", "frames"],
    ]  # fmt: skip


def test_a_method_list_runs_each_into_its_folder_and_the_report_shows_them(tmp_path):
    write_demo(tmp_path / "in", n_frames=3)
    methods = "method=[vtc, deformation_transfer, expression_cloning]"
    config = CONFIG + [
        "pairs=[{capture: actor, target: broad}]",
        methods,
        "picture_frames=[f0001]",
        "preview=true",
    ]
    run = snakemake(tmp_path, config=config)
    assert run.returncode == 0, run.stderr[-3000:]
    pair = tmp_path / "results" / "actor" / "broad"
    for folder in (pair, pair / "deformation_transfer", pair / "expression_cloning"):
        assert sorted(p.name for p in (folder / "frames").glob("[!.]*")) == [f"f000{k}.obj" for k in range(3)]
        assert (folder / "animation.usdc").is_file() and (folder / "pictures" / "f0001_front.png").is_file()
        assert json.loads((folder / "metrics.json").read_text())["method"] in folder.name + "vtc"
        import cv2

        video = cv2.VideoCapture(str(folder / "preview.mp4"))  # the whole sequence, as a video
        assert video.get(cv2.CAP_PROP_FRAME_COUNT) == 3 and video.read()[1].std() > 10
    frames = [read_mesh(folder / "frames" / "f0001.obj").vertices for folder in
              (pair, pair / "deformation_transfer", pair / "expression_cloning")]  # fmt: skip
    # f0001 is an expression (a smile, the jaw half open, the brows raised): on a frame where the source
    # keeps still, every method gives its displacement (retarget.hold_still), as the demo's two-frame
    # capture, nearly neutral, did
    assert not np.allclose(frames[0], frames[1]) and not np.allclose(frames[0], frames[2])  # three methods
    rows = (tmp_path / "results" / "evaluation.md").read_text().splitlines()[2:]
    methods = ["deformation_transfer", "expression_cloning", "vtc"]
    assert [r.split(" | ")[2] for r in rows] == [m for m in methods for _ in ("frames", "shapes")]
    for folder in (pair, pair / "deformation_transfer", pair / "expression_cloning"):
        assert (folder / "rig.usdc").is_file()  # each method's rig of the demo's shapes
    report = snakemake(tmp_path, "--report", "report.html", config=config)
    assert report.returncode == 0, report.stderr[-3000:]
    html = (tmp_path / "report.html").read_text()
    for caption in ("side by side", "shaded, from the front", "One row per capture"):
        assert caption in html
    assert html.count("f0001_front.png") >= 3  # each method's view


def test_nothing_edited_means_nothing_rerun(finished_run):
    assert planned_jobs(finished_run) == {}


def test_a_finished_run_exits_without_waiting_for_the_schedulers_timers():
    # what the workflow does to this Snakemake (workflow/rules/common.smk): its job rate limiter's timers
    # as daemon threads, which a run that is over does not wait for (1.0-1.3 s of every run that ran a job)
    from snakemake.scheduling.job_scheduler import JobScheduler

    from stages.core.snakemake_exit import exit_without_waiting_for_timers, reevaluate_after

    assert exit_without_waiting_for_timers()  # else this Snakemake renamed the method: runs wait again
    assert JobScheduler._schedule_reevalutation is reevaluate_after
    scheduler = SimpleNamespace(_open_jobs=threading.Semaphore(0))
    before = set(threading.enumerate())
    JobScheduler._schedule_reevalutation(scheduler, 0.05)
    started = set(threading.enumerate()) - before
    assert started and all(thread.daemon for thread in started)
    assert scheduler._open_jobs.acquire(timeout=10)  # and it still wakes the scheduler


@pytest.mark.parametrize(
    ("ending", "status", "message"),
    [
        ("sys.exit(0)", 0, ""),
        ("sys.exit(3)", 3, ""),
        ("sys.exit('it failed')", 1, "it failed"),
        ("\ntry:\n    sys.exit(0)\nexcept SystemExit:\n    raise ValueError('late')", 1, "ValueError: late"),
    ],
)
def test_a_snakemake_process_ends_with_its_status_and_exit_handlers(tmp_path, ending, status, message):
    """The workflow ends its Snakemake without the interpreter's teardown (core.snakemake_exit): the status
    is the one given to sys.exit, what was printed comes out, and the exit handlers run (a temporary
    folder's removal, Snakemake's own among them); read twice, the workflow sets this up once."""
    code = "import sys, tempfile; from stages.core.snakemake_exit import exit_without_teardown; "
    code += "exit_without_teardown(); exit_without_teardown(); "
    code += "folder = tempfile.TemporaryDirectory(); print(folder.name, end=''); " + ending
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == status
    assert done.stdout and not Path(done.stdout).exists()
    assert done.stderr.strip().splitlines()[-1:] == ([message] if message else [])


def test_a_stage_ends_with_its_status_and_its_output(tmp_path):
    """A stage's process ends without the interpreter's teardown (core.cli.exit_now): its status, its
    files and what it printed are those of an ordinary exit."""
    from tests.meshes import quad_grid

    write_mesh(quad_grid(), tmp_path / "neutral.obj")
    check = [sys.executable, "-m", "stages.check_inputs", "--neutral"]
    good = subprocess.run([*check, str(tmp_path / "neutral.obj"), "--out", str(tmp_path / "ok.json")],
                          capture_output=True, text=True)  # fmt: skip
    assert good.returncode == 0, good.stderr
    assert json.loads((tmp_path / "ok.json").read_text())["frames"] == 0
    bad = subprocess.run([*check, str(tmp_path / "missing.obj"), "--out", str(tmp_path / "bad.json")],
                         capture_output=True, text=True)  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "missing.obj" in bad.stderr
    assert not (tmp_path / "bad.json").exists()


def test_editing_one_frame_reruns_only_its_chunk_and_the_usd(finished_run):
    frame = finished_run / "in" / "captures" / "actor" / "frames" / "f0003.obj"
    original = frame.read_bytes()
    mesh = read_mesh(frame)
    try:
        write_mesh(mesh.with_vertices(mesh.vertices * 1.001), frame)
        # f0003 is in the second job of two frames (chunk_001): that chunk is checked again and
        # solved again per target, each target's frames gathered again (one job per pair, not per
        # frame), then each target's USD ...
        expected = {"check_frames": 1, "transfer": 2, "frames": 2, "usd_export": 2, "all": 1}
        # ... and the figures (only that chunk is scored again, by its transfer job, then joined), the
        # pictures of the sequence (f0003 is pictured), the sheet of that frame, the table
        expected |= {"metrics": 2, "pictures": 2, "sheet": 2, "evaluation": 1}
        # ... and the capture's weights over its shapes (once), each target's rig and its correction (one
        # job); the shapes themselves are not transferred again
        expected |= {"shape_weights": 1, "rig": 2}
        plan = Plan(finished_run)
        assert plan.counts == expected
        assert {(j["target"], j["chunk"]) for j in plan.of("transfer")} == {
            ("broad", "chunk_001"),
            ("narrow", "chunk_001"),
        }
        assert {j["frame"] for j in plan.of("sheet")} == {"f0003"}
    finally:
        frame.write_bytes(original)
    assert planned_jobs(finished_run) == {}


def test_editing_one_shape_reruns_the_shape_set_and_the_rigs_not_the_frames(finished_run):
    shape = finished_run / "in" / "captures" / "actor" / "shapes" / "smile.obj"
    original = shape.read_bytes()
    mesh = read_mesh(shape)
    try:
        write_mesh(mesh.with_vertices(mesh.vertices * 1.001), shape)
        # the shape set is checked again and transferred per target (one job each, all four shapes
        # as right-hand sides of the pair's factored system), gathered, the weights solved again,
        # each target's rig, correction and shape scores remade, and the table
        expected = {"check_frames": 1, "transfer": 2, "shapes": 2, "shape_weights": 1}
        expected |= {"rig": 2, "shape_set_metrics": 2}
        expected |= {"evaluation": 1, "all": 1}
        plan = Plan(finished_run)
        assert plan.counts == expected
        assert {j["chunk"] for j in plan.of("transfer")} == {"shapes"}
    finally:
        shape.write_bytes(original)
    assert planned_jobs(finished_run) == {}


def test_a_capture_with_shapes_gets_a_rig_played_by_its_weights(finished_run):
    from pxr import Usd, UsdGeom, UsdSkel, UsdValidation

    pair = finished_run / "results" / "actor" / "broad"
    names = sorted(DEMO_SHAPES)
    assert sorted(p.name for p in (pair / "shapes").glob("[!.]*")) == [f"{n}.obj" for n in names]
    target = read_mesh(finished_run / "in" / "targets" / "broad" / "neutral.obj")
    shapes = np.stack([read_mesh(pair / "shapes" / f"{n}.obj").vertices for n in names])
    assert all(read_mesh(pair / "shapes" / f"{n}.obj").same_topology(target) for n in names)
    weights = json.loads((finished_run / "results" / "actor" / "weights.json").read_text())
    assert weights["shapes"] == names and weights["frames"] == [f"f{k:04d}" for k in range(N_FRAMES)]
    assert all(0 <= w <= 1 for row in weights["weights"] for w in row)
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    for name in ("rig.usdc", "rig_residual.usdc"):
        stage = Usd.Stage.Open(str(pair / name))
        assert [e.GetMessage() for e in context.Validate(stage)] == [], name
        assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, N_FRAMES - 1)
    animation = UsdSkel.Animation(stage.GetPrimAtPath("/broad/Skeleton/Animation"))
    assert list(animation.GetBlendShapesAttr().Get()) == names
    face = UsdGeom.Mesh(stage.GetPrimAtPath("/broad/face"))
    for k in range(N_FRAMES):  # with its correction, the rig plays every transferred frame
        w = np.asarray(animation.GetBlendShapeWeightsAttr().Get(k))
        np.testing.assert_allclose(w, weights["weights"][k], atol=1e-6)
        played = np.asarray(face.GetPointsAttr().Get(k)) + np.einsum("k,kvd->vd", w, shapes - target.vertices)
        frame = read_mesh(pair / "frames" / f"f{k:04d}.obj").vertices
        np.testing.assert_allclose(played, frame, atol=1e-4)


def test_a_shape_set_alone_gets_a_rig_with_the_configured_names(tmp_path):
    write_demo(tmp_path / "in", n_frames=1)
    shutil.rmtree(tmp_path / "in" / "captures" / "actor" / "frames")
    config = CONFIG + ["pairs=[{capture: actor, target: narrow}]", "shape_names={jaw_open: jawOpen}"]
    run = snakemake(tmp_path, config=config + ["rig_usda=true"])
    assert run.returncode == 0, run.stderr[-3000:]
    pair = tmp_path / "results" / "actor" / "narrow"
    assert not (pair / "frames").exists() and not (pair / "animation.usdc").exists()
    assert not (pair / "rig_residual.usdc").exists()  # no frames, nothing to correct
    text = (pair / "rig.usda").read_text()
    assert 'blendShapes = ["blink", "brow_raise", "jawOpen", "smile"]' in text
    assert sorted(p.name for p in (pair / "shapes").glob("[!.]*")) == [
        f"{n}.ply" for n in sorted(DEMO_SHAPES)
    ]
    rows = (tmp_path / "results" / "evaluation.md").read_text().splitlines()[2:]
    assert [r.split(" | ")[:4] for r in rows] == [["| actor", "narrow", "vtc", "shapes"]]


def test_editing_a_landmark_file_reruns_that_pairs_correspondence_and_frames(finished_run):
    landmarks = finished_run / "in" / "targets" / "broad" / "landmarks.json"
    original = landmarks.read_text()
    chunks = N_FRAMES // FRAMES_PER_JOB
    try:
        landmarks.write_text(original.replace("[", "[ ", 1) + "\n")  # same points, new content
        # the correspondence: one job, from the alignment to the topology correction
        expected = {"target_landmarks": 1, "target_landmark_picture": 1, "target_parts": 1,
                    "correspondence": 1, "usd_export": 1, "all": 1}  # fmt: skip
        expected |= {"transfer": chunks, "frames": 1, "metrics": 1}
        expected |= {"pictures": 1, "sheet": len(PICTURED), "evaluation": 1}
        # the pair's shape set: transferred again (one more job), gathered, its rig and scores
        expected["transfer"] += 1
        expected |= {"shapes": 1, "rig": 1, "shape_set_metrics": 1}
        plan = Plan(finished_run)
        assert plan.counts == expected
        assert all(job["target"] == "broad" for rule in expected if rule not in ("all", "evaluation")
                   for job in plan.of(rule))  # fmt: skip
    finally:
        landmarks.write_text(original)


def test_editing_a_photo_frames_landmarks_reruns_its_check_and_its_chunk(finished_run):
    landmarks = finished_run / "in" / "captures" / "actor_photos" / "frames" / "p0002.landmarks.json"
    original = landmarks.read_text()
    try:
        landmarks.write_text(original.replace("[", "[ ", 1) + "\n")  # same points, new content
        # p0002 is in the second chunk of two photos: its check and its job, then the figures
        plan = Plan(finished_run)
        assert [j["chunk"] for j in plan.of("check_frames")] == ["chunk_001"]
        assert [(j["capture"], j["chunk"]) for j in plan.of("analogy2d")] == [("actor_photos", "chunk_001")]
        assert "transfer" not in plan.counts
    finally:
        landmarks.write_text(original)
    assert planned_jobs(finished_run) == {}


def test_a_built_input_set_never_writes_into_the_users_folders(tmp_path):
    """inputs: demo builds into demo/; naming your folders without inputs=folders is an error."""
    write_demo(tmp_path / "in", n_frames=2)
    before = sorted(p.relative_to(tmp_path) for p in (tmp_path / "in").rglob("*"))
    run = snakemake(tmp_path, "--dry-run", config=["captures_dir=in/captures", "targets_dir=in/targets"])
    assert run.returncode != 0
    assert "captures_dir and targets_dir are read only with inputs: folders" in run.stdout + run.stderr
    assert sorted(p.relative_to(tmp_path) for p in (tmp_path / "in").rglob("*")) == before
    plan = dry_run(tmp_path, config=[])
    assert "demo/captures/actor/neutral.obj" in plan and "in/captures" not in plan


def test_usd_is_valid_and_holds_the_frames(finished_run):
    from pxr import Usd, UsdGeom, UsdValidation

    pair = finished_run / "results" / "actor" / "broad"
    stage = Usd.Stage.Open(str(pair / "animation.usdc"))
    context = UsdValidation.ValidationContext(UsdValidation.ValidationRegistry().GetOrLoadAllValidators())
    assert [e.GetMessage() for e in context.Validate(stage)] == []
    assert UsdGeom.GetStageUpAxis(stage) == "Y" and UsdGeom.GetStageMetersPerUnit(stage) == 0.01
    assert stage.GetTimeCodesPerSecond() == 30 and stage.GetFramesPerSecond() == 30
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0, N_FRAMES - 1)
    mesh = UsdGeom.Mesh(stage.GetDefaultPrim().GetChild("face"))
    assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
    assert UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st").GetInterpolation() == "faceVarying"
    for k in (0, N_FRAMES - 1):
        points = np.asarray(mesh.GetPointsAttr().Get(k))
        np.testing.assert_allclose(points, read_mesh(pair / "frames" / f"f{k:04d}.obj").vertices, atol=1e-5)


BLENDER_CHECK = """
import sys, json
import bpy
path, frames = sys.argv[1], json.loads(sys.argv[2])
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.usd_import(filepath=path)
scene = bpy.context.scene
obj = next(o for o in scene.objects if o.type == "MESH")
out = {}
for k in frames:
    scene.frame_set(k)
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = evaluated.to_mesh()
    local = [v.co[:] for v in mesh.vertices]
    out[k] = {"local": local, "world": [(obj.matrix_world @ v.co)[:] for v in mesh.vertices]}
    evaluated.to_mesh_clear()
print("RESULT" + json.dumps(out))
"""


def test_blender_reads_the_animation(finished_run):
    # bpy bundles its own USD libraries, which clash with usd-core in one process: ask a fresh interpreter
    if importlib.util.find_spec("bpy") is None:
        pytest.skip("bpy (Blender 4.2 as a module) is not installed: pip install -e .[dev] on Python 3.11")
    pair = finished_run / "results" / "actor" / "broad"
    frames = [0, N_FRAMES - 1]
    run = subprocess.run(
        [sys.executable, "-c", BLENDER_CHECK, str(pair / "animation.usdc"), json.dumps(frames)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    evaluated = json.loads(run.stdout.split("RESULT", 1)[1])
    for k in frames:
        expected = read_mesh(pair / "frames" / f"f{k:04d}.obj").vertices
        # the mesh Blender evaluates at frame k is our frame k, vertex for vertex
        np.testing.assert_allclose(np.array(evaluated[str(k)]["local"]), expected, atol=1e-5)
        # and Blender (4.2) stands it up in its Z-up world: our Y-up (x, y, z) is its (x, -z, y)
        world = np.array(evaluated[str(k)]["world"])
        np.testing.assert_allclose(world, expected[:, [0, 2, 1]] * [1, -1, 1], atol=1e-4)


@pytest.mark.parametrize(
    "config, message",
    [
        (CONFIG + ["colour=blue"], "Additional properties are not allowed"),
        (CONFIG + ["fps=fast"], "fps"),
        (
            ["inputs=folders", "captures_dir=nowhere", "targets_dir=in/targets"],
            "captures_dir 'nowhere' is not a folder",
        ),
        (CONFIG + ["pairs=[{capture: actor_photos, target: broad}]"], "photos pair with photos"),
        (CONFIG + ["method=eri", "pairs=[{capture: actor, target: broad}]"], "none is for meshes"),
        (CONFIG + ["method=[eri]"], "meshes take vtc, deformation_transfer, expression_cloning"),
        (CONFIG + ["method=[vtc, vtc]"], "['vtc', 'vtc'] is not valid"),
        (CONFIG + ["picture_frames=[]"], "picture_frames"),
    ],
    ids=[
        "unknown-key",
        "wrong-type",
        "missing-folder",
        "2d-onto-3d",
        "2d-method-on-meshes",
        "2d-methods-on-meshes",
        "method-twice",
        "no-picture-frames",
    ],  # fmt: skip
)
def test_bad_configuration_fails_before_any_work_with_a_clear_message(finished_run, config, message):
    run = snakemake(finished_run, "--dry-run", config=config)
    assert run.returncode != 0
    assert message in run.stdout + run.stderr


def test_a_photo_capture_with_only_mesh_targets_says_which_targets_there_are(finished_run, tmp_path):
    import shutil

    shutil.copytree(finished_run / "in" / "captures" / "actor_photos", tmp_path / "captures" / "actor_photos")
    shutil.copytree(finished_run / "in" / "targets" / "broad", tmp_path / "targets" / "broad")
    folders = [f"captures_dir={tmp_path / 'captures'}", f"targets_dir={tmp_path / 'targets'}"]
    run = snakemake(tmp_path, "--dry-run", config=["inputs=folders", *folders])
    assert run.returncode != 0
    assert (
        "capture 'actor_photos' holds photos but no target does: the targets are broad (meshes)"
        in run.stdout + run.stderr
    )


def test_the_refined_correspondence_matches_every_source_vertex(tmp_path):
    write_demo(tmp_path / "in", n_frames=2)
    shutil.rmtree(tmp_path / "in" / "captures" / "actor" / "shapes")  # the correspondence is the subject
    config = CONFIG + ["pairs=[{capture: actor, target: narrow}]", "correspondence=refined", "pictures=false"]
    run = snakemake(tmp_path, config=config)
    assert run.returncode == 0, run.stderr[-3000:]
    pair = tmp_path / "results" / "actor" / "narrow"
    source = read_mesh(tmp_path / "in" / "captures" / "actor" / "neutral.obj")
    assert len(np.load(pair / "topology" / "kept.npy")) == source.n_vertices  # topology correction drops none
    report = json.loads((pair / "refinement.json").read_text())
    assert report["matched"] == source.n_vertices and report["paper_matched"] < source.n_vertices
    assert read_image(pair / "refinement_slide.png")[0].std() > 0.02  # the picture of the residual slide
    with np.load(pair / "correspondence_refined.npz") as refined:
        assert refined["matched"].all() and np.isfinite(refined["target_points"]).all()
    frames = sorted((pair / "frames").glob("[!.]*"))
    assert [f.name for f in frames] == ["f0000.ply", "f0001.ply"]


def test_the_real_face_demo_writes_what_the_workflow_expects_and_nothing_else(tmp_path):
    """The demo (inputs: demo) builds from the shipped sample exactly the files its rule declares."""
    from stages.datasets import sample_demo
    from stages.datasets.registry import resolve_inputs

    inputs = resolve_inputs({"inputs": "demo", "frames_per_job": 25})
    assert sample_demo.main(["--captures-dir", str(tmp_path / "demo" / "captures"), "--targets-dir",
                             str(tmp_path / "demo" / "targets"), "--frames", "30"]) == 0  # fmt: skip
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert written == sorted(inputs.built)
    actor = read_mesh(tmp_path / "demo" / "captures" / "actor" / "neutral.obj")
    assert actor.n_vertices == 9409 and actor.corner_uvs is not None  # ICT FaceKit's face region, with UVs
    remeshed = read_mesh(tmp_path / "demo" / "targets" / "ict_c_remeshed" / "neutral.ply")
    assert not remeshed.same_topology(actor)
    assert len(inputs.shapes["actor"]) == 9
    photo, _ = read_image(tmp_path / "demo" / "captures" / "actor_photos" / "neutral.jpg")
    assert photo.shape[:2] == (419, 311)
    # no landmark file beside the photos: the workflow detects them
    assert not list((tmp_path / "demo" / "captures" / "actor_photos").rglob("*.landmarks.json"))
