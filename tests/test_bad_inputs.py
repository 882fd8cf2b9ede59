"""Bad input met as a user meets it: one clear message naming the file, before heavy work, nothing lost."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stages.core.image_io import ImageInfo, read_image, write_image
from stages.core.mesh_io import read_mesh, write_mesh
from stages.datasets.demo import write_demo, write_demo_photos
from tests.meshes import quad_grid

ROOT = Path(__file__).resolve().parents[1]


def run(workdir: Path, captures="in/captures", pair="{capture: actor, target: broad}", extra=()):
    config = ["inputs=folders", f"captures_dir={captures}", "targets_dir=in/targets", "frames_per_job=2"]
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir)]
    command += ["--cores", "2", "--config", *config, f"pairs=[{pair}]", *extra]
    return subprocess.run(command, capture_output=True, text=True)


def checksums(folder: Path) -> dict[str, str]:
    return {
        str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()
    }


# Each behaviour below runs the workflow for its first case; its other cases run the stage that finds the
# problem in-process (the same command line a rule gives it), since the message, not the wiring, differs.


def refused_by_stage(capsys, stage, argv: list[str], out: Path) -> str:
    """What a stage says as it refuses its input (in-process): it exits with an error and writes nothing."""
    code = stage.main([str(a) for a in argv])
    assert code != 0
    assert not out.exists()
    return capsys.readouterr().err


def refused_by_checks(capsys, neutral: Path, frames: list[Path], out: Path) -> str:
    """stages.check_inputs on a neutral and its frames, as the rules check_frames and check_target run it."""
    from stages import check_inputs

    frame_arguments = ["--frames", *frames] if frames else []
    return refused_by_stage(capsys, check_inputs, ["--neutral", neutral, *frame_arguments, "--out", out], out)


@pytest.mark.parametrize(
    "problem, message",
    [
        ("other-topology", "does not have the source neutral's topology"),  # through the workflow
        ("other-units", "times the neutral's size"),
        ("garbage", "cannot be read as a mesh"),
        ("stl-vertices-meet", "STL stores each triangle's corners apart"),
    ],
)
def test_a_bad_frame_stops_the_run_before_heavy_work(tmp_path, capsys, problem, message):
    write_demo(tmp_path / "in", n_frames=4)
    frame = tmp_path / "in" / "captures" / "actor" / "frames" / "f0002.obj"
    if problem == "stl-vertices-meet":  # an STL capture whose lips meet in one frame
        import pymeshlab

        capture = tmp_path / "in" / "captures" / "actor"
        shutil.rmtree(capture / "shapes")  # the frames are what this is about
        mesh = read_mesh(frame)
        moved = mesh.vertices.copy()
        moved[5] = moved[6]
        write_mesh(mesh.with_vertices(moved), frame)
        for obj in [capture / "neutral.obj", *sorted((capture / "frames").glob("*.obj"))]:
            meshes = pymeshlab.MeshSet()
            meshes.load_new_mesh(str(obj))
            meshes.save_current_mesh(str(obj.with_suffix(".stl")))
            obj.unlink()
        frame = frame.with_suffix(".stl")
    elif problem == "other-topology":
        write_mesh(quad_grid(), frame)
    elif problem == "other-units":
        mesh = read_mesh(frame)
        write_mesh(mesh.with_vertices(mesh.vertices * 10), frame)  # centimetres written as millimetres
    else:
        frame.write_bytes(b"\x00\xffnot a mesh" * 100)
    before = checksums(tmp_path / "in")
    if problem != "other-topology":  # the stage the rule check_frames runs
        capture = frame.parents[1]
        frames = sorted(p for p in (capture / "frames").iterdir() if p.suffix == frame.suffix)
        neutral = capture / f"neutral{frame.suffix}"
        said = refused_by_checks(capsys, neutral, frames, tmp_path / "checked.json")
        assert message in said and frame.name in said, said
        assert checksums(tmp_path / "in") == before
        return
    result = run(tmp_path)
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert message in output and str(frame.name) in output
    results = tmp_path / "results" / "actor" / "broad"
    assert not (results / "mesh_image.exr").exists()  # stopped before the correspondence work
    assert not (results / "frames").exists()
    assert checksums(tmp_path / "in") == before  # inputs are only read


@pytest.fixture(scope="module")
def odd_names_run(tmp_path_factory) -> Path:
    """One run over names a user's folders have: a captures folder with a space; two captures whose
    names have a space and a non-ASCII letter and differ only in punctuation, one with a stray file and a
    hidden one among its frames; and a target with a face listed twice. Every rule's command sees these."""
    work = tmp_path_factory.mktemp("names")
    write_demo(work / "in", n_frames=2)
    target = work / "in" / "targets" / "broad" / "neutral.obj"
    lines = target.read_text().splitlines(keepends=True)
    target.write_text("".join(lines) + next(line for line in lines if line.startswith("f ")))  # a face twice
    captures = work / "in" / "my captures"
    (work / "in" / "captures").rename(captures)
    actor = captures / "actor"
    shutil.rmtree(actor / "shapes")  # names are the subject, not the rig (test_rigs)
    shutil.copytree(actor, captures / ODD_NAMES[1])  # rule names are fixed; folder names live in wildcards
    actor.rename(captures / ODD_NAMES[0])
    (captures / ODD_NAMES[0] / "frames" / "notes.txt").write_text("taken on Tuesday")
    (captures / ODD_NAMES[0] / "frames" / ".DS_Store").write_bytes(b"\x00\x01")
    pairs = ", ".join(f"{{capture: {name}, target: broad}}" for name in ODD_NAMES)
    result = run(work, captures="in/my captures", pair=pairs, extra=["picture_frames=[f0001]"])
    assert result.returncode == 0, result.stderr[-2000:]
    return work


ODD_NAMES = ("a-b café", "a_b café")


def test_spaces_non_ascii_names_stray_files_and_duplicate_faces_just_work(odd_names_run):
    target = odd_names_run / "in" / "targets" / "broad" / "neutral.obj"
    n_faces = sum(line.startswith("f ") for line in target.read_text().splitlines())
    pair = odd_names_run / "results" / ODD_NAMES[0] / "broad"
    assert sorted(f.name for f in (pair / "frames").glob("[!.]*")) == ["f0000.obj", "f0001.obj"]
    assert (pair / "animation.usdc").is_file()
    assert (pair / "sheets" / "f0001.png").is_file() and (pair / "metrics.json").is_file()
    assert read_mesh(pair / "frames" / "f0001.obj").n_faces == n_faces  # no face lost


def test_captures_whose_names_differ_only_in_punctuation_each_get_their_results(odd_names_run):
    for name in ODD_NAMES:
        pair = odd_names_run / "results" / name / "broad"
        assert sorted(p.name for p in (pair / "frames").glob("[!.]*")) == ["f0000.obj", "f0001.obj"]
        assert (pair / "animation.usdc").is_file()


# -- meshes -------------------------------------------------------------------------------------------

MESHES = {
    "neutral": "in/captures/actor/neutral.obj",
    "frame": "in/captures/actor/frames/f0001.obj",
    "target": "in/targets/broad/neutral.obj",
}


def spoil_mesh(path: Path, problem: str) -> None:
    data = path.read_bytes()
    if problem == "empty":
        path.write_bytes(b"")
    elif problem == "truncated":  # cut in the middle of the last face line, as a failed copy leaves it
        last = data.rstrip(b"\n").rfind(b"\n")
        path.write_bytes(data[: last + (len(data) - last) // 2])
    elif problem == "missing-vertex":  # a vertex line lost: pymeshlab alone would abort the process
        lines = data.decode().splitlines(keepends=True)
        del lines[next(i for i, line in enumerate(lines) if line.startswith("v "))]
        path.write_text("".join(lines))
    else:  # one vertex's coordinates not finite
        lines = data.decode().splitlines(keepends=True)
        k = next(i for i, line in enumerate(lines) if line.startswith("v ")) + 7
        lines[k] = "v 1.0 nan 2.0\n" if problem == "nan" else "v inf 1.0 -inf\n"
        path.write_text("".join(lines))


def assert_stopped_before_heavy_work(tmp_path, result, named: Path, message: str, pair="actor/broad"):
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert message in output, output[-3000:]
    assert str(named.name) in output
    results = tmp_path / "results" / pair
    for heavy in ("alignment.json", "mesh_image.exr", "correspondence.npz", "frames", "animation.usdc"):
        assert not (results / heavy).exists(), heavy  # stopped before the correspondence work


@pytest.mark.parametrize(
    "where, problem, message",
    [
        ("neutral", "empty", "the file is empty"),  # through the workflow; the rest through check_inputs
        ("frame", "empty", "the file is empty"),
        ("neutral", "truncated", "cut off (truncated)"),
        ("frame", "truncated", "cut off (truncated)"),
        ("target", "truncated", "cut off (truncated)"),
        ("neutral", "nan", "have NaN or infinite coordinates"),
        ("frame", "nan", "have NaN or infinite coordinates"),
        ("target", "inf", "have NaN or infinite coordinates"),
        ("neutral", "missing-vertex", "a face refers to a vertex that does not exist"),
        ("frame", "missing-vertex", "a face refers to a vertex that does not exist"),
    ],
)
def test_an_unusable_mesh_stops_the_run_at_the_input_checks(tmp_path, capsys, where, problem, message):
    write_demo(tmp_path / "in", n_frames=2)
    path = tmp_path / MESHES[where]
    spoil_mesh(path, problem)
    before = checksums(tmp_path / "in")
    if (where, problem) != ("neutral", "empty"):
        capture = tmp_path / "in" / "captures" / "actor"
        neutral, frames = capture / "neutral.obj", sorted((capture / "frames").glob("*.obj"))
        if where == "target":
            neutral, frames = path, []
        said = refused_by_checks(capsys, neutral, frames, tmp_path / "checked.json")
        assert message in said and path.name in said and "export or copy the file again" in said, said
        assert checksums(tmp_path / "in") == before
        return
    result = run(tmp_path)
    assert_stopped_before_heavy_work(tmp_path, result, path, message)
    assert "export or copy the file again" in result.stdout + result.stderr  # what to do
    used = "targets/broad" if where == "target" else "actor"
    assert not (tmp_path / "results" / used / "landmarks.json").exists()
    assert checksums(tmp_path / "in") == before


def test_a_capture_without_frames_or_shapes_is_a_configuration_error(tmp_path):
    write_demo(tmp_path / "in", n_frames=2)
    for folder in ("frames", "shapes"):
        for pose in (tmp_path / "in" / "captures" / "actor" / folder).iterdir():
            pose.unlink()
    before = checksums(tmp_path / "in")
    result = run(tmp_path)
    assert result.returncode != 0
    assert "actor: no frames (expected meshes in" in result.stdout + result.stderr
    assert "or a shape set in" in result.stdout + result.stderr
    assert not (tmp_path / "results").exists()  # nothing at all ran
    assert checksums(tmp_path / "in") == before


def test_two_files_for_one_shape_are_a_configuration_error(tmp_path):
    write_demo(tmp_path / "in", n_frames=2)
    shapes = tmp_path / "in" / "captures" / "actor" / "shapes"
    write_mesh(read_mesh(shapes / "smile.obj"), shapes / "smile.ply")
    result = run(tmp_path)
    assert result.returncode != 0
    assert (
        "several files for the shape 'smile' (smile.obj, smile.ply); keep one"
        in result.stdout + result.stderr
    )
    assert not (tmp_path / "results").exists()


def test_a_shape_of_another_topology_stops_the_run_at_the_input_checks(tmp_path):
    write_demo(tmp_path / "in", n_frames=2)
    shape = tmp_path / "in" / "captures" / "actor" / "shapes" / "blink.obj"
    write_mesh(read_mesh(tmp_path / "in" / "targets" / "broad" / "neutral.obj"), shape)  # another mesh
    result = run(tmp_path)
    assert_stopped_before_heavy_work(
        tmp_path, result, shape, "frame does not have the source neutral's topology"
    )


# -- landmark files beside a mesh ---------------------------------------------------------------------


def spoil_landmarks(path: Path, problem: str) -> None:
    data = json.loads(path.read_text())
    points = data["points"]
    if problem == "count":
        data["points"] = points[:67]
    elif problem == "duplicates":
        points[40] = list(points[39])
    elif problem == "nan":
        points[30][2] = float("nan")
    elif problem == "far":  # millimetres given for a mesh in centimetres
        data["points"] = [[10 * c for c in p] for p in points]
        data["extra"] = {k: [10 * c for c in v] for k, v in data["extra"].items()}
    elif problem == "2d":
        data["points"] = [p[:2] for p in points]
    elif problem == "layout":  # another detector's layout, named as such
        data["layout"] = "mediapipe468"
    if problem == "invalid-json":
        path.write_text(json.dumps(data)[:-40])
    else:
        path.write_text(json.dumps(data))


@pytest.mark.parametrize(
    "whose, problem, message",
    [
        ("target", "count", "needs 68 points, the file has 67; give all 68"),  # through the workflow
        ("target", "duplicates", "same place (duplicates: 39, 40)"),
        ("target", "nan", "landmarks 30 contain NaN or infinite values"),
        ("target", "far", "units off the mesh surface"),
        ("target", "2d", "must each have 3 coordinates ([x, y, z], in the mesh's units)"),
        ("target", "invalid-json", "not valid JSON"),
        ("target", "layout", "layout 'mediapipe468' is not supported; use 'ibug68'"),
        # the capture's landmarks.json goes through the same stage: two cases show it
        ("capture", "count", "needs 68 points, the file has 67; give all 68"),
        ("capture", "far", "units off the mesh surface"),
    ],
)
def test_a_bad_landmark_file_stops_the_run_before_the_correspondence(
    tmp_path, capsys, whose, problem, message
):
    from stages import landmarks3d

    write_demo(tmp_path / "in", n_frames=2)
    path = tmp_path / ("in/captures/actor" if whose == "capture" else "in/targets/broad") / "landmarks.json"
    spoil_landmarks(path, problem)
    before = checksums(tmp_path / "in")
    if (whose, problem) != ("target", "count"):  # the stage the rules source_ and target_landmarks run
        mesh = next(p for p in path.parent.iterdir() if p.stem == "neutral")
        out = tmp_path / "used.json"
        said = refused_by_stage(capsys, landmarks3d, ["--mesh", mesh, "--landmarks", path, "--out", out], out)
        assert message in said and path.name in said, said
        assert checksums(tmp_path / "in") == before
        return
    result = run(tmp_path)
    assert_stopped_before_heavy_work(tmp_path, result, path, message)
    used = tmp_path / "results" / ("actor" if whose == "capture" else "targets/broad") / "landmarks.json"
    assert not used.exists()  # no landmarks written from the bad file
    assert checksums(tmp_path / "in") == before


# -- photos -------------------------------------------------------------------------------------------

PHOTO_PAIR = "{capture: actor_photos, target: broad_photo}"


@pytest.fixture(scope="module")
def demo_photos(tmp_path_factory) -> Path:
    """The 2D demo with two frames, rendered once for the module."""
    root = tmp_path_factory.mktemp("photos")
    write_demo_photos(root / "captures", root / "targets", n_frames=2)
    return root


def write_photos(root: Path, demo_photos: Path) -> tuple[Path, Path]:
    """A copy of the 2D demo: (capture folder, target photo)."""
    shutil.copytree(demo_photos, root)
    return root / "captures" / "actor_photos", root / "targets" / "broad_photo" / "neutral.png"


def photos_of(capture: Path, target: Path) -> list[Path]:
    return [capture / "neutral.png", *sorted((capture / "frames").glob("*.png")), target]


def rewrite(path: Path, info: ImageInfo | None = None, alpha: bool = False) -> None:
    rgb, _ = read_image(path)
    if alpha:  # a soft vignette, so the alpha written back can be compared
        ys, xs = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
        fade = 1 - ((xs - rgb.shape[1] / 2) ** 2 + (ys - rgb.shape[0] / 2) ** 2) / (rgb.shape[0] ** 2)
        info = ImageInfo("uint8", 4, np.clip(fade, 0, 1).astype(np.float32))
    write_image(path, rgb, info)


def write_cmyk_jpeg(png: Path) -> Path:
    image = pytest.importorskip("PIL.Image")
    rgb, _ = read_image(png)
    jpeg = png.with_suffix(".jpg")
    image.fromarray((rgb * 255).round().astype(np.uint8)).convert("CMYK").save(jpeg, quality=95)
    with image.open(jpeg) as written:
        assert written.mode == "CMYK"
    png.unlink()
    return jpeg


@pytest.mark.parametrize("kind", ["rgba", "grayscale", "16-bit", "cmyk-jpeg"])  # rgba through the workflow
def test_grayscale_16_bit_alpha_and_cmyk_photos_just_work(tmp_path, demo_photos, kind):
    capture, target = write_photos(tmp_path / "in", demo_photos)
    if kind == "cmyk-jpeg":  # OpenImageIO reads a CMYK JPEG as RGB (no colour management)
        write_cmyk_jpeg(capture / "frames" / "p0001.png")
    else:
        info = {"grayscale": ImageInfo("uint8", 1), "16-bit": ImageInfo("uint16", 3), "rgba": None}[kind]
        for photo in photos_of(capture, target):
            rewrite(photo, info, alpha=kind == "rgba")
    before = checksums(tmp_path / "in")
    frames = tmp_path / "results" / "actor_photos" / "broad_photo" / "frames"
    if kind == "rgba":
        result = run(tmp_path, pair=PHOTO_PAIR)
        assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
    else:  # the stage the rule analogy2d runs
        from stages import analogy2d

        made = sorted(p for p in (capture / "frames").iterdir() if not p.name.endswith(".json"))
        argv = ["--source-neutral", capture / "neutral.png", "--source-frames", *made]
        argv += ["--target-neutral", target, "--out-dir", frames, "--intermediates", tmp_path / "made"]
        assert analogy2d.main([str(a) for a in argv]) == 0
    assert sorted(f.name for f in frames.glob("[!.]*")) == ["p0000.png", "p0001.png"]
    expected, target_info = read_image(target)
    for frame in frames.glob("[!.]*"):
        image, info = read_image(frame)  # the target photo's size, bit depth, channels and alpha
        assert image.shape == expected.shape
        assert (info.format, info.channels) == (target_info.format, target_info.channels)
        if kind == "rgba":
            np.testing.assert_allclose(info.alpha, target_info.alpha, atol=1 / 255)
    assert checksums(tmp_path / "in") == before


@pytest.mark.parametrize(
    "problem, message",
    [
        ("frame-size", "a capture's photos must all have one size"),  # through the workflow
        ("truncated-png", "cut off (truncated)"),
        ("truncated-jpeg", "cut off (truncated)"),
        ("truncated-target", "cut off (truncated)"),
        ("landmarks-count", "needs 68 points, the file has 67"),
        ("landmarks-invalid-json", "not valid JSON"),
    ],
)
def test_an_unusable_photo_or_its_landmarks_stop_the_run_at_the_input_checks(
    tmp_path, capsys, demo_photos, problem, message
):
    capture, target = write_photos(tmp_path / "in", demo_photos)
    frame = capture / "frames" / "p0001.png"
    named = frame
    if problem == "frame-size":  # not resized: a frame of another size is refused
        rgb, _ = read_image(frame)
        write_image(frame, rgb[10:-10, 20:])
    elif problem in ("truncated-png", "truncated-target"):
        named = target if problem == "truncated-target" else frame
        data = named.read_bytes()
        named.write_bytes(data[: len(data) // 2])
    elif problem == "truncated-jpeg":
        rgb, _ = read_image(frame)
        frame.unlink()
        named = frame.with_suffix(".jpg")
        write_image(named, rgb)
        data = named.read_bytes()
        named.write_bytes(data[: len(data) // 2])
    elif problem == "landmarks-count":
        named = frame.with_suffix(".landmarks.json")
        spoil_landmarks(named, "count")
    else:
        named = capture / "landmarks.json"
        spoil_landmarks(named, "invalid-json")
    before = checksums(tmp_path / "in")
    if problem != "frame-size":
        frames = sorted(p for p in (capture / "frames").iterdir() if not p.name.endswith(".json"))
        neutral, frames = (target, []) if named == target else (capture / "neutral.png", frames)
        said = refused_by_checks(capsys, neutral, frames, tmp_path / "checked.json")
        assert message in said and named.name in said, said
        assert checksums(tmp_path / "in") == before
        return
    result = run(tmp_path, pair=PHOTO_PAIR)
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert message in output and named.name in output, output[-3000:]
    results = tmp_path / "results" / "actor_photos" / "broad_photo"
    assert not (results / "frames").exists() and not (results / "intermediates").exists()
    assert checksums(tmp_path / "in") == before


# -- configuration (unknown keys, wrong types, a missing captures_dir: tests/test_workflow.py) ---------


@pytest.mark.parametrize(
    "config, message",
    [
        (["targets_dir=nowhere"], "targets_dir 'nowhere' is not a folder"),
        (["frames_per_job=0"], "frames_per_job"),
        (["pairs=[{capture: nobody, target: broad}]"], "pairs: no capture 'nobody'"),
    ],
    ids=["missing-targets-folder", "out-of-range", "unknown-capture"],
)
def test_a_bad_configuration_stops_before_any_job(tmp_path, config, message):
    write_demo(tmp_path / "in", n_frames=2)
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(tmp_path)]
    command += [
        "--cores",
        "2",
        "--config",
        "inputs=folders",
        "captures_dir=in/captures",
        "targets_dir=in/targets",
    ]
    result = subprocess.run(command + config, capture_output=True, text=True)
    assert result.returncode != 0
    assert message in result.stdout + result.stderr
    assert not (tmp_path / "results").exists()


def test_a_target_named_like_a_folder_the_results_keep_is_refused(tmp_path):
    # <results_dir>/<capture>/logs/ holds the capture's own logs: a target "logs" would write into it
    write_demo(tmp_path / "in", n_frames=2)
    (tmp_path / "in" / "targets" / "broad").rename(tmp_path / "in" / "targets" / "logs")
    result = run(tmp_path, pair="{capture: actor, target: logs}")
    assert result.returncode != 0
    said = result.stdout + result.stderr
    assert "target 'logs': <results_dir>/<capture>/logs/ holds the results' own files; rename that" in said
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("suffix", [".ply", ".off", ".obj"])
def test_nan_coordinates_that_pymeshlab_would_drop_are_found_in_every_text_and_binary_format(
    tmp_path, capsys, suffix
):
    from stages import check_inputs

    mesh = quad_grid()
    vertices = mesh.vertices.copy()
    vertices[[7, 9]] = [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]]
    write_mesh(mesh.with_vertices(vertices), tmp_path / f"neutral{suffix}")
    code = check_inputs.main(
        ["--neutral", str(tmp_path / f"neutral{suffix}"), "--out", str(tmp_path / "c.json")]
    )
    assert code == 2 and not (tmp_path / "c.json").exists()
    assert f"neutral{suffix}: 2 vertices (7, 9) have NaN or infinite coordinates" in capsys.readouterr().err


def test_a_photo_without_a_face_stops_with_a_message_that_says_to_give_landmarks(tmp_path, demo_photos):
    capture, target = write_photos(tmp_path / "in", demo_photos)
    grey, info = read_image(target)
    write_image(target, np.full_like(grey, 0.5), info)  # a wall, not a face
    (target.parent / "landmarks.json").unlink()  # so they must be detected
    before = checksums(tmp_path / "in")
    result = run(tmp_path, pair=PHOTO_PAIR)
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert f"{target.relative_to(tmp_path)}: no face found; write a landmarks.json beside the photo" in output
    assert not (tmp_path / "results" / "actor_photos" / "broad_photo" / "frames").exists()
    assert checksums(tmp_path / "in") == before
