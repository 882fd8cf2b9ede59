"""2D expression analogy on the shared VTC solver: synthetic photos whose answer is known."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stages import analogy2d
from stages.analogy2d import eri_appearance, frame_geometry, vtc_appearance, warp
from stages.core.image_io import read_image, rgb_to_yuv, write_image
from stages.core.landmarks import Landmarks
from stages.core.render import render_front
from stages.datasets.demo import actor


@pytest.fixture(scope="module")
def photo():
    """A rendered synthetic face as a photo, with its landmarks projected into it (pixels)."""
    face = actor()
    front, up = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    image, (centre, right, up, front, span) = render_front(face.mesh, front, up, 320)
    rgb = image.astype(np.float32) / 255

    def to_pixels(points):
        offset = points - centre
        return np.stack([offset @ right / span + 0.5, 0.5 - offset @ up / span], 1) * 320

    landmarks = face.landmarks()
    return rgb, landmarks.mapped(to_pixels)


def expressive_version(rgb, landmarks, amount=1.0):
    """The photo smiling and frowning: landmarks moved smoothly, plus forehead-like furrows in the face."""
    moved = landmarks.points.copy()
    moved[[48, 54]] += amount * np.array([[-3.0, -4.0], [3.0, -4.0]])  # mouth corners up and out
    moved[17:27, 1] -= amount * 3.0  # brows up
    expressive_landmarks = Landmarks(moved, dict(landmarks.extra))
    warped = warp(
        rgb, analogy2d.pull_contour_inwards(landmarks.points), analogy2d.pull_contour_inwards(moved)
    )
    face = analogy2d.face_mask(moved, rgb.shape[:2], 0)
    ys, xs = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
    between = (ys > moved[30, 1]) & (ys < moved[57, 1])  # nose to lower lip: smile folds
    furrows = amount * 0.06 * np.sin(xs / 2.5) * np.exp(-(((xs - 160) / 40.0) ** 2)) * between
    return np.clip(warped + (furrows * face)[..., None], 0, 1), expressive_landmarks


def psnr(a, b, mask):
    return 10 * np.log10(1.0 / ((a - b)[mask] ** 2).mean())


def test_mapping_a_synthetic_expression_onto_its_own_neutral_reproduces_it(photo):
    rgb, landmarks = photo
    expressive, expressive_landmarks = expressive_version(rgb, landmarks)
    geometry = frame_geometry(rgb, landmarks, expressive, expressive_landmarks, rgb, landmarks)
    truth_y = rgb_to_yuv(geometry.source_expressive)[..., 0]
    vtc = rgb_to_yuv(vtc_appearance(geometry))[..., 0]
    eri = rgb_to_yuv(eri_appearance(geometry))[..., 0]
    warp_only = rgb_to_yuv(geometry.target_warped)[..., 0]
    assert psnr(vtc, truth_y, geometry.face) >= 40.0
    # measured: VTC 54.9 dB, ERI 51.5 dB, the warp alone 39.5 dB
    assert psnr(vtc, truth_y, geometry.face) > psnr(warp_only, truth_y, geometry.face) + 5
    assert psnr(vtc, truth_y, geometry.face) > psnr(eri, truth_y, geometry.face)
    assert psnr(eri, truth_y, geometry.face) > psnr(warp_only, truth_y, geometry.face)


def test_with_the_sources_transforms_everywhere_and_its_own_exterior_a_self_map_is_exact(photo):
    """What the robustness check loses is the boundary, not the solve: given the expressive
    photo's exterior and the source's transforms in the margin too, VTC reproduces it."""
    rgb, landmarks = photo
    expressive, expressive_landmarks = expressive_version(rgb, landmarks)
    geometry = frame_geometry(rgb, landmarks, expressive, expressive_landmarks, rgb, landmarks)
    truth_y = rgb_to_yuv(geometry.source_expressive)[..., 0]
    given = vtc_appearance(geometry, exterior=geometry.source_expressive, source_margin=True)
    given_y = rgb_to_yuv(given)[..., 0]
    np.testing.assert_allclose(given_y[geometry.face], truth_y[geometry.face], atol=1e-6)  # float32 photos
    plain = rgb_to_yuv(vtc_appearance(geometry))[..., 0]
    assert np.abs(plain - truth_y)[geometry.face].max() > 1e-3


def test_the_warp_follows_motion_between_the_points_that_they_do_not_give(photo, monkeypatch):
    """Cheeks that bulge 2.5 pixels up between the points (no landmark moves with them): the optical
    flow from S' to the landmark-warped S finds it, and the warped target follows (a self-map, so the
    warped target should be S' itself)."""
    from stages.analogy2d import remap

    rgb, landmarks = photo
    _, expressive_landmarks = expressive_version(rgb, landmarks)  # its points, without its furrows
    p, moved = landmarks.points, expressive_landmarks.points
    expressive = warp(rgb, analogy2d.pull_contour_inwards(p), analogy2d.pull_contour_inwards(moved))
    rows, cols = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]].astype(np.float32)
    bulge = np.zeros((*rgb.shape[:2], 2), np.float32)
    for centre in ((p[31] + p[3]) / 2, (p[35] + p[13]) / 2):  # between the nose and the jaw line
        radius = 0.12 * np.linalg.norm(p[45] - p[36])
        bulge[..., 1] += 2.5 * np.exp(-((cols - centre[0]) ** 2 + (rows - centre[1]) ** 2) / (2 * radius**2))
    expressive = remap(expressive, np.stack([cols, rows], -1) + bulge)

    def warped_psnr():
        geometry = frame_geometry(rgb, landmarks, expressive, expressive_landmarks, rgb, landmarks)
        warped, truth = (rgb_to_yuv(x)[..., 0] for x in (geometry.target_warped, geometry.source_expressive))
        return psnr(warped, truth, geometry.features)

    followed = warped_psnr()
    monkeypatch.setattr(analogy2d, "residual_motion", lambda e, warped, *_: np.zeros((*warped.shape[:2], 2)))
    by_the_points = warped_psnr()
    print(f"warped target against S': {by_the_points:.1f} dB by the points alone, {followed:.1f} followed")
    assert followed > by_the_points + 4.0  # measured: 50.4 -> 56.1 dB


def test_the_frames_of_a_capture_share_one_systems_pattern_and_each_gives_its_own_result(photo):
    """A video's frames are solved on one pattern (the union of their solved regions) while it grows
    little, each factorization reusing its analysis: the pictures are each frame's own. A frame whose
    face moves far starts a pattern of its own; a frame alone has none."""
    rgb, landmarks = photo
    frames = [expressive_version(rgb, landmarks, amount) for amount in (0.4, 0.7, 1.0)]
    geometries = [frame_geometry(rgb, landmarks, image, marks, rgb, landmarks) for image, marks in frames]
    motions = [analogy2d.feature_motion(landmarks, marks, landmarks) for _, marks in frames]
    regions = [analogy2d.solved_region(motion, rgb.shape[:2]) for motion in motions]
    assert all((region == g.face).all() for region, g in zip(regions, geometries, strict=True))
    assert not all((region == regions[0]).all() for region in regions)  # each frame solves its own pixels
    shared = analogy2d.shared_systems(regions)
    assert shared[0] is shared[1] is shared[2] is not None
    for geometry, system in zip(geometries, shared, strict=True):
        assert np.abs(vtc_appearance(geometry, shared=system) - vtc_appearance(geometry)).max() <= 1e-6
    assert system.factor.solver.symbolic_call_count == 1
    far = np.roll(regions[0], 40, axis=1)
    apart = analogy2d.shared_systems([regions[0], regions[1], far])
    assert apart[0] is apart[1] and apart[2] is None
    assert analogy2d.shared_systems(regions[:1]) == [None]


def test_no_expression_returns_the_target_unchanged(photo):
    rgb, landmarks = photo
    geometry = frame_geometry(rgb, landmarks, rgb, landmarks, rgb, landmarks)
    np.testing.assert_allclose(vtc_appearance(geometry), rgb, atol=2e-4)


def test_a_source_that_brightens_brightens_the_targets_face_without_a_seam(photo):
    """A source photo 8 % brighter in its expression (its exposure, or light on a smile's cheeks) makes
    the target's face 8 % brighter: held at the target's neutral values, the face's surroundings pinned
    its low frequencies and VTC kept the neutral's level (analogy2d.exterior_luminance). The change
    fades out beyond the face, with no step anywhere."""
    rgb, landmarks = photo
    geometry = frame_geometry(rgb, landmarks, np.clip(rgb * 1.08, 0, 1), landmarks, rgb, landmarks)
    target_y = rgb_to_yuv(rgb)[..., 0]
    result_y = rgb_to_yuv(vtc_appearance(geometry))[..., 0]
    lit = geometry.features & (target_y > 0.05) & (target_y < 0.85)  # neither black nor clipped
    assert abs(np.median(result_y[lit] / target_y[lit]) - 1.08) < 0.01
    far = analogy2d.face_mask(landmarks.points[:68], rgb.shape[:2], 80)
    np.testing.assert_allclose(result_y[~far], target_y[~far], atol=1e-6)  # the rest of the photo
    # its gain goes smoothly from 1.08 to 1 (at most 0.006 between two pixels, measured): a seam (the
    # surroundings held, or lifted within the solve's crop alone) would step by the whole 0.08
    seen = target_y > 0.05
    gain = result_y / np.maximum(target_y, 0.05)
    down = np.abs(gain[1:] - gain[:-1])[seen[1:] & seen[:-1]]
    across = np.abs(gain[:, 1:] - gain[:, :-1])[seen[:, 1:] & seen[:, :-1]]
    assert max(down.max(), across.max()) < 0.02, (down.max(), across.max())


def test_the_solved_face_loses_a_blotch_of_brightness_and_keeps_its_detail(photo):
    """VTC integrates the source's per-pixel transforms, and on a large photo their small errors add up
    into smooth blotches that ERI's ratio does not have (analogy2d.low_frequencies): the solved face
    takes its low frequencies from the warped target brightened as the source brightens (here not at
    all), and keeps its fine detail."""
    rgb, landmarks = photo
    geometry = frame_geometry(rgb, landmarks, rgb, landmarks, rgb, landmarks)
    target_y = rgb_to_yuv(geometry.target_warped)[..., 0]
    ys, xs = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
    centre = landmarks.points[30]  # the nose tip
    blotch = 0.05 * np.exp(-((xs - centre[0]) ** 2 + (ys - centre[1]) ** 2) / (2 * 60.0**2))
    detail = 0.02 * np.sin(xs / 1.5) * np.sin(ys / 1.5)  # a period of some 9 pixels
    face = geometry.features
    solved = np.where(geometry.face, target_y + blotch + detail, target_y)
    source_y = rgb_to_yuv(geometry.source_warped)[..., 0]
    out = analogy2d.low_frequencies(
        geometry, solved, target_y, analogy2d.SourceBrightening(geometry, source_y, source_y)
    )
    left = out - target_y
    # 5 % of the blotch is left, measured (a blotch of sigma 30 pixels, near the low-pass's, kept 19 %)
    assert np.abs(left[face] - detail[face]).mean() < 0.1 * np.abs(blotch[face]).mean()
    # what it keeps of the detail: its correlation with the pattern
    kept = (left[face] * detail[face]).sum() / (detail[face] ** 2).sum()
    assert 0.95 < kept < 1.05, kept  # 1.0002, measured
    np.testing.assert_array_equal(out[~geometry.face], solved[~geometry.face])  # outside the face


def test_the_stage_writes_the_targets_size_and_bit_depth_and_its_warped_pictures(photo, tmp_path):
    rgb, landmarks = photo
    expressive, expressive_landmarks = expressive_version(rgb, landmarks)
    import json

    from stages.core.image_io import ImageInfo

    write_image(tmp_path / "neutral.png", rgb, ImageInfo("uint16", 3))
    (tmp_path / "frames").mkdir()
    write_image(tmp_path / "frames" / "smile.png", expressive, ImageInfo("uint8", 3))
    for path, marks in [
        (tmp_path / "neutral.png", landmarks),
        (tmp_path / "frames" / "smile.png", expressive_landmarks),
    ]:
        data = {
            "layout": "ibug68",
            "points": marks.points.tolist(),
            "extra": {k: v.tolist() for k, v in marks.extra.items()},
        }
        path.with_suffix(".landmarks.json").write_text(json.dumps(data))
    neutral, frame = str(tmp_path / "neutral.png"), str(tmp_path / "frames" / "smile.png")
    kept = tmp_path / "intermediates"
    argv = ["--source-neutral", neutral, "--source-frames", frame, "--target-neutral", neutral,
            "--out-dir", str(tmp_path / "out"), "--intermediates", str(kept)]  # fmt: skip
    assert analogy2d.main(argv) == 0
    result, info = read_image(tmp_path / "out" / "smile.png")
    assert result.shape == rgb.shape and info.format == "uint16"
    warped = ["smile_source_warped.png", "smile_target_warped.png"]
    assert sorted(p.name for p in kept.glob("*.png")) == warped
    assert read_image(kept / "smile_target_warped.png")[0].shape == rgb.shape
    # without the pictures (the workflow's `pictures: false`): the landmarks alone, and the pictures the
    # first run left are gone rather than taken for this run's
    landmarks_before = (kept / "landmarks" / "smile.json").read_bytes()
    assert analogy2d.main([*argv, "--no-warped-pictures"]) == 0
    assert not list(kept.glob("*.png"))
    assert (kept / "landmarks" / "smile.json").read_bytes() == landmarks_before
    assert read_image(tmp_path / "out" / "smile.png")[0].tolist() == result.tolist()


@pytest.mark.parametrize(
    "channels, suffix", [(3, ".png"), (4, ".png"), (1, ".png"), (2, ".png"), (3, ".jpg")]
)
def test_an_8_bit_photo_reads_as_openimageios_own_floats(tmp_path, channels, suffix):
    """read_image takes an 8-bit file's bytes and scales them itself (faster): every level, with or
    without alpha, gives the bits OpenImageIO's conversion to float gives, in contiguous arrays."""
    import OpenImageIO as oiio

    levels = np.arange(256, dtype=np.uint8).reshape(16, 16)
    stored = np.stack([np.roll(levels, k, axis=1) for k in range(channels)], axis=2)
    path = tmp_path / f"levels{suffix}"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(16, 16, channels, oiio.UINT8))
    out.write_image(stored)
    out.close()
    image = oiio.ImageInput.open(str(path))
    floats = np.asarray(image.read_image(oiio.FLOAT)).reshape(16, 16, channels)
    image.close()
    rgb, info = read_image(path)
    colour = floats[..., : 3 if channels >= 3 else 1]
    np.testing.assert_array_equal(rgb, np.repeat(colour, 3 // colour.shape[2], axis=2))
    assert rgb.dtype == np.float32 and rgb.flags.c_contiguous and info.format == "uint8"
    if channels in (2, 4):
        np.testing.assert_array_equal(info.alpha, floats[..., -1])
    else:
        assert info.alpha is None


def test_landmarks_outside_the_image_are_refused(photo, tmp_path):
    rgb, landmarks = photo
    write_image(tmp_path / "neutral.png", rgb)
    import json

    points = landmarks.points.copy()
    points[0] = [-50.0, 10.0]
    (tmp_path / "neutral.landmarks.json").write_text(
        json.dumps({"layout": "ibug68", "points": points.tolist()})
    )
    with pytest.raises(ValueError, match="outside the 320 x 320 image"):
        analogy2d.landmarks_2d(tmp_path / "neutral.png", rgb)


LONDON = Path(__file__).resolve().parents[2] / "shared" / "data" / "london-face-set"


@pytest.mark.skipif(not LONDON.is_dir(), reason=f"London Set photos not found at {LONDON}")
def test_the_london_evaluation_set_has_the_workflow_layout_and_the_papers_size(tmp_path):
    from stages.datasets import london as london_evaluation

    people = ["001", "004"]
    london_evaluation.write_set(LONDON, people, tmp_path / "captures", tmp_path / "targets")
    captures = london_evaluation.capture_paths(tmp_path / "captures", people)
    for neutral, frames in captures.values():
        assert read_image(neutral)[0].shape == (419, 311, 3) and [f.name for f in frames] == ["smile.png"]
    references = london_evaluation.reference_paths(tmp_path / "targets", people)
    assert list(references) == [("london_001", "001"), ("london_004", "004")]
    smile = read_image(references[("london_001", "001")][0])[0]
    np.testing.assert_array_equal(
        smile, read_image(captures["london_001"][1][0])[0]
    )  # the person's own smile


def test_the_warps_map_is_piecewise_affine_over_the_points_triangles_on_every_pixel():
    """backward_map draws each triangle and looks pixels up exactly only on edges: every pixel reads
    where its own Delaunay triangle's barycentrics put it among the moved points (scipy's find_simplex
    for every pixel, the map as it was computed before), to float32's precision."""
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(5)
    width, height = 240, 160
    to_points = np.concatenate(
        [rng.uniform([40, 20], [200, 140], (60, 2)), analogy2d.border_points(width, height)]
    )
    from_points = to_points + rng.normal(0, 4, to_points.shape)
    triangulation = Delaunay(to_points)
    ys, xs = np.mgrid[0:height, 0:width]
    pixels = np.stack([xs.ravel(), ys.ravel()], 1).astype(np.float64)
    simplex = triangulation.find_simplex(pixels)
    assert (simplex >= 0).all()  # the border points hold the whole picture
    affine = triangulation.transform[simplex]
    partial = np.einsum("nij,nj->ni", affine[:, :2], pixels - affine[:, 2])
    bary = np.concatenate([partial, 1 - partial.sum(1, keepdims=True)], axis=1)
    expected = np.einsum("nk,nkd->nd", bary, from_points[triangulation.simplices[simplex]])
    found = analogy2d.backward_map(to_points, from_points, width, height).reshape(-1, 2)
    np.testing.assert_allclose(found, expected, atol=1e-3)


# -- across people, with a known answer: ICT heads rendered as photos (benchmarks/rendered_heads.py) --


@pytest.fixture(scope="module")
def rendered_heads(ict):
    from stages.datasets.ict_photos import RenderedHeads

    return RenderedHeads(ict, size=256)  # each photo rendered once, for every test here


@pytest.fixture(scope="module")
def rendered_pair(rendered_heads):
    """A = identity001 and B = identity003, rendered neutral and with expressions: B's is the answer."""
    expressions = ("neutral", "smile", "jaw_open", "smile_open", "blink", "look_left")
    return {(p, e): rendered_heads.photo(p, e) for p in ("identity001", "identity003") for e in expressions}


def scored(rendered_pair, expression):
    from benchmarks.rendered_heads import transfer_scores

    a, b = "identity001", "identity003"
    photos = [rendered_pair[a, "neutral"], rendered_pair[a, expression], rendered_pair[b, "neutral"]]
    return transfer_scores(*photos, rendered_pair[b, expression])["scores"]


@pytest.mark.parametrize("expression", ["smile", "jaw_open"])
def test_an_expression_onto_another_person_comes_closer_to_their_own(rendered_pair, expression):
    out = scored(rendered_pair, expression)
    assert out["vtc"]["face"][0] > out["nothing"]["face"][0] + 3.0, out  # dB over B's unchanged neutral
    assert out["vtc"]["mouth"][0] > out["nothing"]["mouth"][0] + 6.0, out
    # The photos' alignment uses the points expressions leave in place. Over all 68 the smile's mouth and
    # the open jaw pulled it, moving B's eyes, which the answer keeps still: 20.5 and 18.6 dB there; over
    # the nine still points, with the jaw line's ends that moved all the same, 26.7 and 29.7; without
    # those (still_alignment), 35.5 and 39.3.
    assert out["vtc"]["eyes"][0] > 34.0, out


def test_what_the_source_keeps_still_keeps_the_targets_own_look(rendered_pair):
    """A jaw open leaves the eyes as they are, but VTC's least squares spread the mouth's change into
    them: 40.76 dB there against the warp alone's 42.47 (identity001 onto identity003, 256 px). Held
    where the source keeps still (analogy2d.hold_still), measured: 42.06, and the face 38.73 -> 39.70.
    What was left is the lower lids' thin line moving by a pixel, drawn a pixel off: with the source's
    transforms taken from its luminance low-passed by half a pixel (TRANSFORM_BLUR), 42.75 and 39.78."""
    out = scored(rendered_pair, "jaw_open")
    assert out["vtc"]["eyes"][0] >= out["warp"]["eyes"][0], out
    assert out["vtc"]["face"][0] >= 39.4, out


def test_the_hold_looks_for_the_sources_change_within_a_disk_of_its_reach():
    """A pixel is held where the source changes nothing within HOLD_REACH eye distances of it: a disk. The
    square the hold first looked at reached 1.4 times as far on its diagonals, and its corners left
    square patches in VTC's error on 1350 px photos."""
    size, reach, centre = 41, 5, 20
    change = np.zeros((size, size), np.float32)
    change[centre, centre] = 1.0  # the source changes at one pixel alone
    rows, cols = np.mgrid[0:size, 0:size].astype(np.float32)
    geometry = analogy2d.FrameGeometry(
        source_warped=None, source_expressive=None, target_warped=None,
        target_to_source=np.stack([cols, rows], axis=2), face=np.ones((size, size), bool), features=None,
        openings={}, eye_distances=((reach + 0.1) / analogy2d.HOLD_REACH,) * 2,
    )  # fmt: skip
    solved, target = np.full((size, size), 0.5), np.full((size, size), 0.2)
    out = analogy2d.hold_still(solved, geometry, target, np.zeros_like(change), change)
    assert out[centre + 3, centre + 3] == 0.5  # 4.2 pixels from the change: VTC's
    assert out[centre, centre + reach] == 0.5  # at the reach itself
    assert out[centre + 4, centre + 4] == pytest.approx(0.2)  # 5.7 pixels: the target's own, held
    assert out[centre + reach + 1, centre] == pytest.approx(0.2)


def test_points_that_moved_with_the_expression_are_left_out_of_the_photos_alignment():
    """S' onto S: a head turned and scaled between the shots, and an open jaw that moves the jaw line's
    ends (iBUG 0 and 16) too, as on ICT's rendered jaw open. The fit over the nine still points moves the
    eyes' corners, which did not move; refitted without the two, it finds the head's motion."""
    from stages.core.landmarks import STILL_IN_EXPRESSIONS, still_alignment
    from stages.core.similarity import apply_transform, similarity_transform

    rng = np.random.default_rng(3)
    neutral = rng.uniform(50, 250, (68, 2))
    neutral[[36, 45]] = [100, 120], [200, 120]  # the eyes' outer corners, 100 pixels apart
    angle, scale, shift = np.radians(4.0), 1.05, np.array([6.0, -3.0])
    head = scale * np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    expressive = neutral @ head.T + shift
    expressive[[0, 16]] += [[-1.5, 2.5], [1.5, 2.5]]  # the jaw opens
    plain = similarity_transform(expressive[STILL_IN_EXPRESSIONS], neutral[STILL_IN_EXPRESSIONS])
    eyes = [36, 39, 42, 45]
    assert np.abs(apply_transform(plain, expressive[eyes]) - neutral[eyes]).max() > 0.3
    fitted = still_alignment(expressive, neutral)
    np.testing.assert_allclose(apply_transform(fitted, expressive[eyes]), neutral[eyes], atol=1e-9)
    # where nothing moved but the head, every point stays in the fit
    turned_only = still_alignment(neutral @ head.T + shift, neutral)
    np.testing.assert_allclose(turned_only[:2, :2], np.linalg.inv(head))


def test_an_opening_mouth_shows_the_sources_teeth_and_a_blink_closes_the_targets_eyes(rendered_pair):
    # B's photo has neither teeth nor lids over its eyes: the appearance step alone cannot show them
    opened, blinked = scored(rendered_pair, "smile_open"), scored(rendered_pair, "blink")
    assert opened["vtc"]["mouth"][0] > opened["vtc without openings"]["mouth"][0] + 2.5, opened  # 29.3 / 26.0
    assert blinked["vtc"]["eyes"][0] > blinked["vtc without openings"]["eyes"][0] + 1.5, blinked  # 33.3/30.9
    assert blinked["vtc"]["mouth"][0] == blinked["vtc without openings"]["mouth"][0]  # a blink opens no mouth


def test_teeth_from_the_source_take_the_targets_brightness_and_not_its_lips_colour(photo):
    """The source's open mouth (white teeth in pink lips) onto a target whose lips are brown and darker:
    the teeth come out as bright as the target's lips ask (their luminance ratio), and as white as the
    source's; the ratio per channel made them green (London Set sheets: 4.7-10.6 Lab chroma off)."""
    from dataclasses import replace

    import cv2

    rgb, landmarks = photo
    shape = rgb.shape[:2]
    geometry = frame_geometry(rgb, landmarks, rgb, landmarks, rgb, landmarks)
    mouth = analogy2d.polygon_mask(landmarks.points[analogy2d.INNER_LIPS], shape)
    mouth[160:175, 130:190] = True  # an opening, whatever the synthetic face's lips do
    ring = 6
    lips = cv2.dilate(mouth.astype(np.uint8), np.ones((2 * ring + 1,) * 2, np.uint8)).astype(bool) & ~mouth
    source = np.full((*shape, 3), 0.5, np.float32)
    source[lips], source[mouth] = (0.85, 0.45, 0.5), (0.9, 0.9, 0.88)  # pink lips, white teeth
    target = np.full((*shape, 3), 0.4, np.float32)
    target[lips] = (0.45, 0.3, 0.2)  # brown lips, darker
    geometry = replace(geometry, source_expressive=source, openings={"mouth": (mouth, ring)})
    filled = analogy2d.fill_openings(target, geometry)
    inner = cv2.erode(mouth.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # past the blend
    teeth = filled[inner].mean(0)
    luminance = rgb_to_yuv(np.stack([target[lips].mean(0), source[lips].mean(0)])[None])[0, :, 0]
    np.testing.assert_allclose(teeth, np.array([0.9, 0.9, 0.88]) * luminance[0] / luminance[1], atol=0.01)
    assert abs(teeth[0] - teeth[1]) < 0.01  # as white as the source's: no green, no red


def test_the_irises_are_found_and_the_warp_moves_the_targets_iris_by_the_sources_gaze(rendered_pair):
    from stages.core.photo_landmarks import detect_landmarks_2d

    for (person, expression), photo in rendered_pair.items():
        if expression == "blink":
            continue  # no iris to find (frame_geometry keeps a closed eye's iris where it was)
        found = detect_landmarks_2d(photo.image, person)
        for iris in ("iris_left", "iris_right"):  # 1.8 pixels at most, of 256, where the eyes turn 20 degrees
            assert np.linalg.norm(found.extra[iris] - photo.landmarks.extra[iris]) < 2.5, (person, expression)
    a, b = "identity001", "identity003"
    source, looking = rendered_pair[a, "neutral"], rendered_pair[a, "look_left"]
    target, answer = rendered_pair[b, "neutral"], rendered_pair[b, "look_left"]
    geometry = frame_geometry(source.image, source.landmarks, looking.image, looking.landmarks, target.image,
                              target.landmarks)  # fmt: skip

    def pupil(image, near):  # the middle of the black pupil near a point
        y = rgb_to_yuv(image)[..., 0]
        rows, cols = np.mgrid[0 : y.shape[0], 0 : y.shape[1]]
        dark = (y < 0.12) & (np.hypot(cols - near[0], rows - near[1]) < 10)
        return np.array([cols[dark].mean(), rows[dark].mean()])

    for iris in ("iris_left", "iris_right"):
        truth = answer.landmarks.extra[iris]
        before = np.linalg.norm(pupil(target.image, truth) - truth)
        after = np.linalg.norm(pupil(geometry.target_warped, truth) - truth)
        print(f"{iris}: B's pupil {before:.1f} pixels from the answer's, warped {after:.1f}")
        assert before > 6.0 and after < 0.5 * before  # B's pupil follows A's gaze (triangles stretch it)


def test_the_rendered_heads_are_workflow_inputs_with_their_answers_and_exact_landmarks(
    rendered_heads, tmp_path
):
    from stages.core.landmarks import read_landmarks
    from stages.datasets import ict_photos
    from stages.datasets.registry import resolve_inputs

    pair = ict_photos.PAIRS[:1]
    captures, targets = tmp_path / "captures", tmp_path / "targets"
    ict_photos.write_inputs(rendered_heads, captures, targets, pairs=pair)
    ((capture, (neutral, frames)),) = ict_photos.capture_paths(captures, pair).items()
    ((target, target_neutral),) = ict_photos.target_paths(targets, pair).items()
    references = ict_photos.reference_paths(targets, pair)[capture, target]
    written = sorted(p for p in tmp_path.rglob("*") if p.is_file())
    assert written == sorted([neutral, *frames, target_neutral, *references,
                              *ict_photos.landmark_paths(captures, targets, pair)])  # fmt: skip
    for photo in (neutral, *frames, target_neutral, *references):
        points = read_landmarks(ict_photos.landmarks_path(photo), dims=2)
        assert set(points.extra) == {"iris_left", "iris_right"}
        assert (points.points >= 0).all() and (points.points < 256).all()  # inside, the open jaw's chin too
    assert [f.stem for f in frames] == [r.stem for r in references] == list(ict_photos.EXPRESSIONS)
    # what the workflow's build_inputs rule runs and expects (config/ict_photos.yaml)
    inputs = resolve_inputs({"inputs": "ict_photos", "ict_facekit_dir": "ict", "results_dir": "r"})
    assert inputs.command.startswith("python -m stages.datasets.ict_photos --ict ict")
    assert len(inputs.captures) == 5 and len(inputs.targets) == 5 and len(inputs.built_references) == 8
