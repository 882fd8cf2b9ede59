"""The quality figures on cases whose answer is known."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from stages.core.mesh_io import Mesh
from stages.evaluation import metrics
from stages.evaluation import table as evaluation
from tests.meshes import quad_grid

ICT = Path(__file__).resolve().parents[2] / "shared" / "data" / "ict-facekit"


def test_error_is_zero_for_the_reference_and_binned_by_size():
    rng = np.random.default_rng(0)
    truth = rng.normal(size=(500, 3))
    error, moving = metrics.per_vertex_error(truth, truth)
    assert moving.all() or moving.sum() > 450
    assert metrics.error_bins(error)["<0.1%"] == 1.0
    error, _ = metrics.per_vertex_error(truth, 1.01 * truth)  # every displacement 1 % too long
    np.testing.assert_allclose(error, 0.01, atol=1e-9)
    assert metrics.error_bins(error) == {"<0.1%": 0.0, "0.1-0.5%": 0.0, "0.5-2%": 1.0, ">=2%": 0.0}
    error, _ = metrics.per_vertex_error(truth, 0.97 * truth)
    assert metrics.error_bins(error)[">=2%"] == 1.0


def test_vertices_that_do_not_move_are_left_out_of_the_error():
    truth = np.zeros((10, 3))
    truth[:4, 0] = 1.0
    error, moving = metrics.per_vertex_error(truth, truth + 0.5)
    assert moving.tolist() == [True] * 4 + [False] * 6 and len(error) == 4


def face_points() -> np.ndarray:
    """68 points where the lid, lip and jaw landmarks sit at known places."""
    points = np.zeros((68, 3))
    points[:, 0] = np.linspace(-1, 1, 68)  # distinct, irrelevant positions
    points[metrics.NOSE_BRIDGE] = [0, 2, 0]
    points[metrics.CHIN] = [0, -2, 0]  # face height 4
    points[metrics.NOSE_TIP] = [0, 1, 0]
    for (upper, lower), x in zip(
        metrics.LID_PAIRS["left"] + metrics.LID_PAIRS["right"], [1, 1.2, -1, -1.2], strict=True
    ):
        points[upper] = [x, 1.5, 0]
        points[lower] = [x, 1.3, 0]  # gap 0.2
    for (upper, lower), x in zip(metrics.INNER_LIP_PAIRS, [-0.1, 0, 0.1], strict=True):
        points[upper] = [x, -1.0, 0]
        points[lower] = [x, -1.2, 0]  # gap 0.2
    points[list(metrics.MOUTH_CORNERS)] = [[-0.5, -1.1, 0], [0.5, -1.1, 0]]  # width 1
    return points


def test_lid_lip_and_jaw_figures():
    neutral = face_points()
    assert metrics.landmark_figures(neutral, neutral) == pytest.approx(
        {"lid_left": 1.0, "lid_right": 1.0, "lips": 0.2, "jaw": 0.0}
    )
    frame = neutral.copy()
    for upper, lower in metrics.LID_PAIRS["left"]:
        frame[upper] = frame[lower] + [0, 0.05, 0]  # left eye closes to a quarter of its gap
    for upper, lower in metrics.INNER_LIP_PAIRS:
        frame[lower] = frame[upper]  # lips meet
    frame[metrics.CHIN] += [0, -0.4, 0]  # the chin drops by a tenth of the face height
    figures = metrics.landmark_figures(neutral, frame)
    assert figures == pytest.approx({"lid_left": 0.25, "lid_right": 1.0, "lips": 0.0, "jaw": 0.1})


def test_surface_check_finds_flips_collapses_spikes_and_new_intersections():
    grid = quad_grid(12, 12)
    check = metrics.SurfaceCheck(grid, size=1.0)
    clean = check(grid.vertices)
    assert clean == {"flipped_faces": 0, "collapsed_faces": 0, "spikes": 0, "max_departure": 0.0,
                     "new_self_intersections": 0}  # fmt: skip
    middle = 6 * 12 + 6
    spiked = grid.vertices.copy()
    spiked[middle, 2] += 0.5
    assert check(spiked)["spikes"] >= 1 and check(spiked)["flipped_faces"] == 0
    flipped = grid.vertices.copy()
    spacing = grid.vertices[12, 0] - grid.vertices[0, 0]  # vertex (i, j) is i * 12 + j, x grows with i
    flipped[middle, 0] += 1.3 * spacing  # past its neighbour in x: the faces between turn over
    assert check(flipped)["flipped_faces"] > 0
    folded = grid.vertices.copy()
    folded[:, 2] = 0.0
    right = folded[:, 0] > np.median(folded[:, 0])
    pivot = np.median(folded[:, 0])
    folded[right, 0] = pivot - 0.8 * (folded[right, 0] - pivot)  # fold the right half back under the left
    folded[right, 2] = 0.02 * (
        folded[right, 1] - folded[right, 1].mean()
    )  # ... tilted, so that it cuts through
    assert check(folded)["new_self_intersections"] > 0


def test_collapsed_faces_are_counted():
    grid = quad_grid(6, 6)
    check = metrics.SurfaceCheck(grid, size=1.0)
    squashed = 0.1 * grid.vertices  # every face keeps 1 % of its area
    assert check(squashed)["collapsed_faces"] == len(grid.triangles())


@pytest.mark.skipif(not ICT.is_dir(), reason=f"ICT FaceKit data not found at {ICT}")
def test_ict_blinks_self_mapping_and_the_known_lid_gaps():
    from stages.datasets.ict_capture import ACTOR, landmarks_of
    from stages.datasets.ict_evaluation import EXPRESSIONS, expressive
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    neutral = kit.face_region(kit.vertices(identity=ACTOR))
    frames = [
        expressive(kit, ACTOR, EXPRESSIONS[name])[: neutral.n_vertices]
        for name in ("e2_blink", "e3_jaw_open")
    ]
    landmarks = landmarks_of(kit, neutral).points
    rows = metrics.mesh_metrics(neutral, frames, landmarks, neutral, landmarks, frames, references=frames)
    blink, jaw = rows
    # the fact: a full eyeBlink leaves 8-23 % of the lid gap at ICT's landmarks
    assert 0.08 <= blink["source_lid_left"] <= 0.23 and 0.08 <= blink["source_lid_right"] <= 0.23
    assert blink["blink"] and not jaw["blink"]
    # the truth as the result: every figure agrees exactly, nothing flips or drifts
    for row in rows:
        assert row["lid_difference"] == 0 and row["E <0.1%"] == 1.0 and row["drift"] == 0.0
        assert row["flipped_faces"] == row["source_flipped_faces"]
        assert row["new_self_intersections"] == row["source_new_self_intersections"]
    assert blink["source_flipped_faces"] > 0  # the model's own lids fold as they close: flips to compare with
    assert jaw["source_jaw"] > 0.05 and jaw["target_jaw"] == jaw["source_jaw"]
    # a result that leaves the eyes open is caught
    stale = metrics.mesh_metrics(
        neutral, frames[:1], landmarks, neutral, landmarks, [neutral.vertices], frames[:1]
    )
    assert stale[0]["lid_difference"] > 0.7 and stale[0]["E <0.1%"] < 0.5


@pytest.mark.skipif(not ICT.is_dir(), reason=f"ICT FaceKit data not found at {ICT}")
def test_the_model_s_own_blink_on_another_face_keeps_more_of_its_gap_than_the_source():
    """Why the lid figure is also given against the reference: ICT's additive blink on identity b
    (the evaluation's target b, same mesh) leaves a larger share of b's wider neutral gap."""
    from stages.datasets.ict_capture import ACTOR, TARGETS, landmarks_of
    from stages.datasets.ict_evaluation import EXPRESSIONS, expressive
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    source = kit.face_region(kit.vertices(identity=ACTOR))
    target = kit.face_region(kit.vertices(identity=TARGETS["ict_b"]))
    n = source.n_vertices
    blink = expressive(kit, ACTOR, EXPRESSIONS["e2_blink"])[:n]
    truth = expressive(kit, TARGETS["ict_b"], EXPRESSIONS["e2_blink"])[:n]
    (row,) = metrics.mesh_metrics(
        source, [blink], landmarks_of(kit, source).points, target, landmarks_of(kit, target).points,
        [truth], references=[truth],
    )  # fmt: skip
    assert row["lid_difference_to_reference"] == 0 and row["E <0.1%"] == 1.0
    assert row["reference_lid_left"] == row["target_lid_left"]
    assert row["lid_difference"] > 0.03  # the known answer itself misses the source's ratio


def test_the_evaluation_table_gathers_every_pair_and_method(tmp_path):
    paths = []
    for method, share in (("vtc", 0.995), ("deformation_transfer", 0.9)):
        summary = {"E <0.1%": share, "flipped_faces": 0, "lid_difference_on_blinks": 0.01}
        document = {"capture": "a", "target": "b", "method": method, "summary": summary}
        paths.append(tmp_path / method / "metrics.json")
        paths[-1].parent.mkdir()
        paths[-1].write_text(json.dumps(document))
    timing = tmp_path / "results" / "a" / "b" / "timing" / "chunk_000.obj.json"
    timing.parent.mkdir(parents=True)
    timing.write_text(json.dumps({"frames": ["f0", "f1"], "seconds": [0.01, 0.03]}))
    out = tmp_path / "out"
    argv = ["--metrics", *map(str, paths), "--timing", str(timing), "--out-csv", str(out / "e.csv"),
            "--out-markdown", str(out / "e.md"), "--out-html", str(out / "e.html")]  # fmt: skip
    assert evaluation.main(argv) == 0
    table = (out / "e.md").read_text().splitlines()
    assert table[2].startswith("| a | b | deformation_transfer | 90.0% |")
    assert table[3].startswith("| a | b | vtc | 99.5% |") and table[3].endswith("| 20.0 |")  # ms per frame
    assert "ms_per_frame" not in (out / "e.csv").read_text()  # the CSV stays the same run to run
    assert "<td>99.5%</td>" in (out / "e.html").read_text()


def test_a_shape_set_is_a_row_of_its_own_that_names_its_worst_shape(tmp_path):
    frames = {"capture": "a", "target": "b", "method": "vtc", "summary": {"reference_mean": 0.01}}
    shapes = frames | {"rows": "shapes", "summary": {"reference_mean": 0.02}}
    shapes["frames"] = [
        {"frame": "jawOpen", "reference_mean": 0.05},
        {"frame": "eyeBlink_L", "reference_mean": 0.01},
    ]
    paths = [tmp_path / "metrics.json", tmp_path / "shape_metrics.json"]
    for path, document in zip(paths, (frames, shapes), strict=True):
        path.write_text(json.dumps(document))
    out = tmp_path / "out"
    argv = ["--metrics", *map(str, paths), "--out-csv", str(out / "e.csv"),
            "--out-markdown", str(out / "e.md"), "--out-html", str(out / "e.html")]  # fmt: skip
    assert evaluation.main(argv) == 0
    table = (out / "e.md").read_text().splitlines()
    assert table[0] == "| capture | target | method | rows | to reference (face h.) | worst shape |"
    assert table[2] == "| a | b | vtc | frames | 1.00% | — |"
    assert table[3] == "| a | b | vtc | shapes | 2.00% | jawOpen (5.00%) |"


def test_a_mesh_without_triangles_area_is_not_counted_as_flipped():
    mesh = Mesh(
        np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0], [0, 1, 0]]),
        np.array([3, 3]),
        np.array([0, 1, 2, 0, 1, 3]),
    )
    check = metrics.SurfaceCheck(mesh, size=1.0)
    moved = mesh.vertices.copy()
    moved[2, 1] = -1.0  # the degenerate triangle gains area: no neutral normal to compare with
    assert check(moved)["flipped_faces"] == 0


def test_chunks_scored_apart_and_joined_give_the_table_of_one_run(tmp_path):
    rows = [{"psnr": 30.0 + k / 3, "ssim": 0.9 + k / 300} for k in range(5)]
    names = [f"f{k:04d}" for k in range(5)]
    info = {"capture": "a", "target": "b", "method": "vtc"}
    metrics.write_outputs(rows, names, info, tmp_path / "whole.json", tmp_path / "whole.csv")
    chunks = [tmp_path / "chunk_000.json", tmp_path / "chunk_001.json"]
    metrics.write_outputs(rows[:2], names[:2], {}, chunks[0], None)
    metrics.write_outputs(rows[2:], names[2:], {}, chunks[1], None)
    assert not (tmp_path / "chunk_000.csv").exists()
    out = ["--out-json", str(tmp_path / "joined.json"), "--out-csv", str(tmp_path / "joined.csv")]
    assert metrics.main(["--merge", *map(str, chunks), "--label", json.dumps(info), *out]) == 0
    for kind in ("json", "csv"):  # the summary is recomputed over all frames
        assert (tmp_path / f"joined.{kind}").read_bytes() == (tmp_path / f"whole.{kind}").read_bytes()
