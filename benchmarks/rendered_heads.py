"""2D analogy across people with a known answer, scored by region: the rendered ICT heads of
``stages/datasets/ict_photos.py``.

Person A's neutral and expression photos are mapped onto person B's neutral
photo; B's own render at the same expression weights is the answer. Scores are
PSNR and SSIM of the luminance (``stages.evaluation.metrics.image_scores``) in
three regions of the answer: the face (the landmarks' hull), the eyes (each
eye's six points, grown by 40 % of the eye's width) and the mouth (the outer
lip, grown by 15 % of its width).

Used by ``benchmarks/bench_2d.py`` (``--ict``) and the tests.
"""

from __future__ import annotations

import numpy as np

from stages.core.landmarks import Landmarks
from stages.datasets.ict_photos import EXPRESSIONS, PAIRS, PEOPLE, Photo, RenderedHeads

REGIONS = ("face", "eyes", "mouth")


def region_masks(landmarks: Landmarks, shape: tuple[int, int]) -> dict[str, np.ndarray]:
    """Face, eyes and mouth of a photo, from its 68 points (see the module docstring)."""
    import cv2

    points = landmarks.points

    def hull(indices, grow: float = 0.0) -> np.ndarray:
        mask = np.zeros(shape, np.uint8)
        cv2.fillConvexPoly(mask, cv2.convexHull(points[indices].astype(np.float32)).astype(np.int32), 1)
        radius = int(round(grow * np.ptp(points[indices, 0])))
        if radius:
            mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1,) * 2))
        return mask.astype(bool)

    return {
        "face": hull(np.arange(68)),
        "eyes": hull(np.arange(36, 42), 0.4) | hull(np.arange(42, 48), 0.4),
        "mouth": hull(np.arange(48, 60), 0.15),
    }


def transfer_scores(source: Photo, expressive: Photo, target: Photo, truth: Photo) -> dict[str, dict]:
    """Method -> region -> (PSNR, SSIM) of A's expression mapped onto B, against B's own; and the images."""
    from stages.analogy2d import eri_appearance, fill_openings, frame_geometry, vtc_appearance
    from stages.evaluation.metrics import image_scores

    geometry = frame_geometry(source.image, source.landmarks, expressive.image, expressive.landmarks,
                              target.image, target.landmarks)  # fmt: skip
    vtc = vtc_appearance(geometry)
    results = {
        "vtc": fill_openings(vtc, geometry),  # what the 2D stage writes (stages.analogy2d.analogy)
        "eri": fill_openings(eri_appearance(geometry), geometry),
        "vtc without openings": vtc,
        "warp": geometry.target_warped,
        "nothing": target.image,
    }
    masks = region_masks(truth.landmarks, truth.image.shape[:2])
    scores = {}
    for method, image in results.items():
        scores[method] = {}
        for region, mask in masks.items():
            figures = image_scores(np.clip(image, 0, 1), truth.image, mask)
            scores[method][region] = (figures["psnr"], figures["ssim"])
    return {"scores": scores, "images": results}


METHODS = ("vtc", "eri", "vtc without openings", "warp", "nothing")
COLUMNS = ["expression", "method"] + [f"{region} {figure}" for region in REGIONS
                                      for figure in ("PSNR mean", "PSNR worst", "SSIM mean")]  # fmt: skip


def known_answer_experiment(heads: RenderedHeads, picture=None, pairs=PAIRS, expressions=tuple(EXPRESSIONS)):
    """Every pair at every expression: rows of COLUMNS (the worst over the pairs beside the mean), and
    with ``picture`` (a path) a sheet of each expression's worst pair for VTC in the face, its eyes and
    mouth enlarged. ``heads`` renders the photos (at its size) and keeps them for other experiments."""
    people = sorted({p for pair in pairs for p in pair})
    photos = {(p, e): heads.photo(p, e) for p in people for e in ("neutral", *expressions)}
    rows, sheet = [], []
    for expression in expressions:
        by_method = {m: {r: [] for r in REGIONS} for m in METHODS}
        worst = None
        for a, b in pairs:
            out = transfer_scores(photos[a, "neutral"], photos[a, expression], photos[b, "neutral"],
                                  photos[b, expression])  # fmt: skip
            for method in METHODS:
                for region in REGIONS:
                    by_method[method][region].append(out["scores"][method][region])
            face_psnr = out["scores"]["vtc"]["face"][0]
            if worst is None or face_psnr < worst[0]:
                worst = (face_psnr, a, b, out["images"])
        for method in METHODS:
            row = [expression, method]
            for region in REGIONS:
                psnr, ssim = np.array(by_method[method][region]).T
                row += [
                    round(float(psnr.mean()), 2),
                    round(float(psnr.min()), 2),
                    round(float(ssim.mean()), 3),
                ]
            rows.append(row)
        _, a, b, images = worst
        faces = "; ".join(f"{r[1]} face {r[2]:.2f} dB (worst {r[3]:.2f})" for r in rows[-len(METHODS) :])
        print(f"{expression}: {faces}; VTC's worst pair {a} -> {b}")
        sheet.append(((a, b, expression), [photos[a, "neutral"].image, photos[a, expression].image,
                      photos[b, "neutral"].image, images["warp"], images["eri"], images["vtc"],
                      photos[b, expression].image], photos[b, expression].landmarks))  # fmt: skip
    if picture is not None:
        write_sheet(sheet, picture)
    return rows


# The face skin that counts as seen from the front: its vertex normals this far towards the camera
FACING = 0.2
OWN_MOTION_COLUMNS = ["expression", "face PSNR mean", "face PSNR worst", "the neutral as it is"]


def own_motion_warp(heads: RenderedHeads, people=PEOPLE, expressions=tuple(EXPRESSIONS)):
    """Where the 2D error lies: each person's neutral render warped by that person's own true motion and
    changed in nothing else, scored in the face against the person's render of the expression; rows of
    OWN_MOTION_COLUMNS (the mean and the worst over the people, and the neutral itself).

    The motion is the model's face skin that faces the camera, its vertices projected through the renders'
    camera and interpolated over the expression's pixels: what a perfect correspondence gives before any
    appearance step, without the parts the skin does not carry (teeth, irises)."""
    from scipy.interpolate import LinearNDInterpolator

    from stages.analogy2d import remap
    from stages.core.contacts import vertex_normals
    from stages.evaluation.metrics import image_scores

    size = heads.size
    skin = heads.part_of_vertex == "M_Face"
    triangles = heads.kit.neutral.triangles()
    ys, xs = np.mgrid[0:size, 0:size]
    pixels = np.stack([xs, ys], -1).reshape(-1, 2).astype(float)
    scores = {e: [] for e in expressions}
    for person in people:
        neutral, _ = heads.vertices(person, "neutral")
        seen = skin & (vertex_normals(neutral, triangles)[:, 2] > FACING)
        # (RenderedHeads.pixels counts from the image's corner, OpenCV's remap from the first pixel's centre)
        at_neutral = heads.pixels(neutral[seen]) - 0.5
        image = heads.photo(person, "neutral").image
        for expression in expressions:
            moved, _ = heads.vertices(person, expression)
            at_moved = heads.pixels(moved[seen]) - 0.5
            read = LinearNDInterpolator(at_moved, at_neutral, fill_value=np.nan)(pixels)
            # (a pixel beyond the seen skin reads its own place)
            read = np.where(np.isnan(read), pixels, read).reshape(size, size, 2).astype(np.float32)
            truth = heads.photo(person, expression)
            face = region_masks(truth.landmarks, (size, size))["face"]
            warped = image_scores(remap(image, read), truth.image, face)["psnr"]
            scores[expression].append([warped, image_scores(image, truth.image, face)["psnr"]])
    rows = []
    for expression, by_person in scores.items():
        warped, still = np.array(by_person).T
        rows.append([expression, round(float(warped.mean()), 2), round(float(warped.min()), 2),
                     round(float(still.mean()), 2)])  # fmt: skip
    return rows


ENLARGED = {"eyes": np.arange(36, 48), "mouth": np.arange(48, 68)}  # the points each enlargement shows


def enlarged(image: np.ndarray, points: np.ndarray, pad: float = 0.2) -> np.ndarray:
    """The part of ``image`` around ``points`` (pixels), grown on every side by ``pad`` of their larger
    extent (the eyes' box, much wider than tall, then shows the lids and the brows' lower edge)."""
    low, high = points.min(0), points.max(0)
    grow = pad * (high - low).max()
    (left, top), (right, bottom) = np.floor(low - grow).astype(int), np.ceil(high + grow).astype(int)
    height, width = image.shape[:2]
    return image[max(top, 0) : min(bottom, height), max(left, 0) : min(right, width)]


def write_sheet(sheet, path) -> None:
    """Per expression: its worst pair's photos and results, then the results' and the answer's eyes and
    mouth enlarged (where the answer's points put them)."""
    from pathlib import Path

    from stages.evaluation.pictures import side_by_side, to_uint8, write_png

    labels = ["A neutral", "A {e}", "B neutral", "warp", "ERI", "VTC", "B {e} (answer)"]
    rows = []
    for (a, b, expression), images, answer_landmarks in sheet:
        names = [label.format(e=expression) for label in labels]
        names[0], names[2] = f"A = {a}", f"B = {b}"
        pictures = [to_uint8(np.clip(i, 0, 1)) for i in images]
        rows.append(side_by_side(pictures, names, 200))
        for region in ("eyes", "mouth"):
            crops = [enlarged(picture, answer_landmarks.points[ENLARGED[region]]) for picture in pictures[3:]]
            # as tall as the sheet's width allows, and no taller than its photos
            width = rows[0].shape[1]
            height = min(200, int(width / sum(crop.shape[1] / crop.shape[0] for crop in crops)))
            crop_names = [f"{name}: {region}" for name in ("warp", "ERI", "VTC", "answer")]
            row = side_by_side(crops, crop_names, height)
            padding = np.zeros((row.shape[0], width - row.shape[1], 3), dtype=row.dtype)
            rows.append(np.concatenate([row, padding], axis=1))
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    write_png(Path(path), np.concatenate(rows, axis=0))
