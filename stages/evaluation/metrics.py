"""Quality figures of a result, per frame: the paper's error E, and what animators look at first.

3D, for every result frame (target topology):

- **Reference** (when the target folder supplies one, see the README): the
  paper's per-vertex error E (its appendix) against the reference's motion,

      E = | |V_TE - V_TN| / |V_RE - V_TN| - 1 |

  over the vertices that move (more than ``MOVING_FRACTION`` of the largest
  reference motion), binned as in its Fig. 11; the distance to the reference;
  and drift, the length of the mean offset from it (a result that slides away
  as a whole). On a self-mapping the reference is the truth; across people
  it is only a sanity check.
- **Eyelids**: the gap between upper and lower lid landmarks over the
  neutral's gap, per eye, on the source and on the result; their difference.
  With a reference, also its gap and the result's difference from it: a
  target's landmarks need not sit where the source's do on the lid margin,
  and a target whose eyes open wider in the neutral keeps more of its gap
  under the same motion, so ICT FaceKit's own blink on another face (its
  ``T + (S' - S)``) does not reach the source's ratio either.
- **Lips**: the inner-lip gap over the neutral mouth width, source and result.
- **Jaw**: the change of the nose-to-chin distance over the neutral face
  height (nose bridge to chin), source and result.
- **Faces**: triangles whose normal turned over (flipped), shrank below
  ``COLLAPSED_AREA`` of their neutral area (collapsed), vertices whose motion
  departs from their neighbours' mean by more than ``SPIKE_FRACTION`` of the
  face height (spikes), and triangles that intersect the mesh where the
  neutral's do not (pymeshlab); the same counts on the source frame, since a
  source's own lids may fold as they close.

2D: PSNR and SSIM of the luminance inside the face (the landmarks' hull, without
the margin the 2D stage solves around it, which lies on hair and background)
against a reference photo, aligned onto the target by a similarity over its
landmarks first (as the 2D stage aligns the expressive photo onto the neutral).

Landmarks are followed through the frames by their barycentric coordinates
on the neutral, so the figures need no landmark detection on results.

    python -m stages.evaluation.metrics --source-neutral S.obj --source-frames F.ply ... \
        --source-landmarks S.json --target-neutral T.obj --target-landmarks T.json --points P.npz ... \
        [--references R.obj ...]
        --out-json M.json --out-csv M.csv
    python -m stages.evaluation.metrics --photos --target-neutral T.png --target-landmarks T.json
        --results R.png ... --references R.png ... --out-json M.json --out-csv M.csv
    python -m stages.evaluation.metrics --merge M_chunk_000.json ... --out-json M.json --out-csv M.csv

The workflow scores a 3D capture chunk by chunk, as it transfers it, so that an
edited frame rescores only its chunk; ``--merge`` joins the chunks' tables in
order and recomputes the summary over all frames.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_json_atomically, write_text_atomically
from stages.core.mesh_io import Mesh, MeshError, read_mesh
from stages.core.output_cache import OutputCache, mesh_parts

BIN_EDGES = (0.001, 0.005, 0.02)  # the paper's Fig. 11: < 0.1 %, 0.1-0.5 %, 0.5-2 %, >= 2 %
BIN_NAMES = ("<0.1%", "0.1-0.5%", "0.5-2%", ">=2%")
MOVING_FRACTION = 0.01
COLLAPSED_AREA = 0.05
SPIKE_FRACTION = 0.02
BLINK_GAP = 0.5  # a frame is a blink frame where the source's lid gap is below this fraction of its neutral's

# iBUG 68 landmark indices (0-based)
LID_PAIRS = {"left": ((43, 47), (44, 46)), "right": ((37, 41), (38, 40))}  # the subject's left and right
INNER_LIP_PAIRS = ((61, 67), (62, 66), (63, 65))
MOUTH_CORNERS = (48, 54)
NOSE_BRIDGE, NOSE_TIP, CHIN = 27, 30, 8


def per_vertex_error(
    true_displacement: np.ndarray, displacement: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """E for every vertex that moves, and the mask of those vertices."""
    true_length = np.linalg.norm(true_displacement, axis=1)
    moving = true_length > MOVING_FRACTION * true_length.max()
    error = np.abs(np.linalg.norm(displacement[moving], axis=1) / true_length[moving] - 1)
    return error, moving


def error_bins(error: np.ndarray) -> dict[str, float]:
    """Fraction of vertices in each of the paper's bins."""
    index = np.searchsorted(BIN_EDGES, error, side="right")
    counts = np.bincount(index, minlength=len(BIN_NAMES))
    return {name: float(c) / max(len(error), 1) for name, c in zip(BIN_NAMES, counts, strict=True)}


def bin_index(error: np.ndarray) -> np.ndarray:
    """Which of the paper's bins each error falls in (0: < 0.1 %, ..., 3: >= 2 %)."""
    return np.searchsorted(BIN_EDGES, error, side="right")


# -- landmark figures ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Tracker:
    """Landmarks as fixed barycentric points of a mesh, to follow them through its frames."""

    corners: np.ndarray
    weights: np.ndarray

    @classmethod
    def on(cls, mesh: Mesh, points: np.ndarray) -> Tracker:
        from stages.core.landmarks import closest_points

        _, corners, weights = closest_points(mesh, points)
        return cls(corners, weights)

    def points(self, vertices: np.ndarray) -> np.ndarray:
        return np.einsum("nk,nkd->nd", self.weights, vertices[self.corners])


def _gap(points: np.ndarray, pairs) -> float:
    return float(np.mean([np.linalg.norm(points[a] - points[b]) for a, b in pairs]))


def face_height(points: np.ndarray) -> float:
    return float(np.linalg.norm(points[NOSE_BRIDGE] - points[CHIN]))


def landmark_figures(neutral: np.ndarray, frame: np.ndarray) -> dict[str, float]:
    """Lid gaps (over the neutral's), inner-lip gap (over mouth width), jaw opening (over face height)."""
    figures = {f"lid_{eye}": _gap(frame, pairs) / _gap(neutral, pairs) for eye, pairs in LID_PAIRS.items()}
    width = np.linalg.norm(neutral[MOUTH_CORNERS[0]] - neutral[MOUTH_CORNERS[1]])
    figures["lips"] = _gap(frame, INNER_LIP_PAIRS) / width
    jaw = np.linalg.norm(frame[NOSE_TIP] - frame[CHIN]) - np.linalg.norm(neutral[NOSE_TIP] - neutral[CHIN])
    figures["jaw"] = float(jaw / face_height(neutral))
    return figures


# -- surface figures -------------------------------------------------------------------------------


def triangle_geometry(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle's area and unit normal (zero for a degenerate one)."""
    cross = np.cross(
        vertices[triangles[:, 1]] - vertices[triangles[:, 0]],
        vertices[triangles[:, 2]] - vertices[triangles[:, 0]],
    )
    length = np.linalg.norm(cross, axis=1)
    return length / 2, cross / np.where(length > 0, length, 1.0)[:, None]


def neighbour_mean_operator(triangles: np.ndarray, n_vertices: int):
    """Sparse matrix giving each vertex the mean of its one-ring neighbours' values."""
    import scipy.sparse as sp

    i = triangles[:, [0, 1, 1, 2, 2, 0]].ravel()
    j = triangles[:, [1, 0, 2, 1, 0, 2]].ravel()
    adjacency = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n_vertices, n_vertices)).tocsr()
    adjacency.data[:] = 1.0  # an edge shared by two triangles counts once
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.where(degree > 0, degree, 1.0)) @ adjacency


def self_intersecting(
    vertices: np.ndarray, triangles: np.ndarray, welded: np.ndarray | None = None
) -> np.ndarray:
    """Indices of triangles that intersect another triangle of the mesh (pymeshlab); two that share a
    corner do not count. ``welded``: per vertex, the vertex it coincides with in the neutral
    (core.parts.weld_map), taken as the same corner: parts that touch by design (lashes, lacrimal fluid and
    eye meshes on the lids: some 780 vertex pairs on ICT's heads) and a UV seam's two copies. Without that
    the count measured exact coincidence: the neutral of bench_whole_head's head_c crossed itself on 6,596
    triangles, and on 6,456 with noise of 1e-9 cm added; welded, on 5,942 and 5,941."""
    import pymeshlab

    if welded is not None:
        triangles = welded[triangles]
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, triangles.astype(np.int32)))
    meshset.compute_selection_by_self_intersections_per_face()
    return np.flatnonzero(meshset.current_mesh().face_selection_array())


def entering_rigid_parts(neutral: Mesh, parts, vertices: np.ndarray) -> int:
    """How many vertices of the deformable parts (skin, gums, attached) lie inside an eyeball or a tooth
    (closed parts, core.parts roles) at ``vertices`` but not in the neutral: Open3D's occupancy, a vote of
    three rays (not the collision pass's own test)."""
    from stages.core.landmarks import ray_casting_scene
    from stages.core.open3d_lite import o3d
    from stages.core.parts import sub_mesh

    deformable = np.concatenate([p.vertices for p in parts if p.role in ("skin", "gums", "attached")])

    def inside(points, part):
        scene = ray_casting_scene(sub_mesh(neutral.with_vertices(points), part.vertices)[0])
        query = o3d.core.Tensor(points[deformable].astype(np.float32))
        return scene.compute_occupancy(query, nsamples=3).numpy() > 0.5

    rigid = [p for p in parts if p.role in ("eyeball", "upper_teeth", "lower_teeth")]
    return sum(int((inside(vertices, p) & ~inside(neutral.vertices, p)).sum()) for p in rigid)


class SurfaceCheck:
    """Flips, collapses, spikes and new self-intersections of frames against a neutral."""

    def __init__(self, neutral: Mesh, size: float, cache: OutputCache | None = None):
        """``cache`` keeps the neutral's own self-intersections (a transfer job scores a source and a
        target neutral; pymeshlab's test is 40 ms on ICT's face, more on a whole head)."""
        self.triangles = neutral.triangles()
        self.neutral = neutral.vertices
        self.area, self.normal = triangle_geometry(self.neutral, self.triangles)
        self.valid = self.area > 1e-12 * size**2
        self.neighbour_mean = neighbour_mean_operator(self.triangles, neutral.n_vertices)
        self.size = size
        from stages.core.parts import weld_map

        self.welded = weld_map(neutral)
        cache = cache or OutputCache(None, [])
        key = cache.key("neutral self-intersections", mesh_parts(neutral))
        intersecting = cache.take_array(key)
        if intersecting is None:
            intersecting = self_intersecting(self.neutral, self.triangles, self.welded)
            cache.keep_array(key, intersecting)
        self.intersecting = set(intersecting.tolist())

    def shape(self, vertices: np.ndarray) -> dict[str, float]:
        """Flips, collapses and spikes alone: without the self-intersection test, the costly part
        (pymeshlab, 0.26 s on a whole head)."""
        area, normal = triangle_geometry(vertices, self.triangles)
        valid = self.valid
        flipped = np.einsum("ij,ij->i", normal[valid], self.normal[valid]) < 0
        collapsed = area[valid] < COLLAPSED_AREA * self.area[valid]
        motion = vertices - self.neutral
        departure = np.linalg.norm(motion - self.neighbour_mean @ motion, axis=1)
        return {
            "flipped_faces": int(flipped.sum()),
            "collapsed_faces": int(collapsed.sum()),
            "spikes": int((departure > SPIKE_FRACTION * self.size).sum()),
            "max_departure": float(departure.max() / self.size),
        }

    def __call__(self, vertices: np.ndarray) -> dict[str, float]:
        new = set(self_intersecting(vertices, self.triangles, self.welded).tolist()) - self.intersecting
        return self.shape(vertices) | {"new_self_intersections": len(new)}


def reference_figures(neutral: np.ndarray, result: np.ndarray, reference: np.ndarray, size: float) -> dict:
    """E bins, distance to the reference and drift; distances over the face height."""
    error, _ = per_vertex_error(reference - neutral, result - neutral)
    offset = result - reference
    figures = {f"E {name}": share for name, share in error_bins(error).items()}
    figures["E median"] = float(np.median(error)) if len(error) else 0.0
    figures["reference_mean"] = float(np.linalg.norm(offset, axis=1).mean() / size)
    figures["reference_max"] = float(np.linalg.norm(offset, axis=1).max() / size)
    figures["drift"] = float(np.linalg.norm(offset.mean(axis=0)) / size)
    return figures


def mesh_metrics(
    source_neutral: Mesh,
    source_frames: list[np.ndarray],
    source_landmarks: np.ndarray,
    target_neutral: Mesh,
    target_landmarks: np.ndarray,
    results: list[np.ndarray],
    references: list[np.ndarray] | None = None,
    cache: OutputCache | None = None,
) -> list[dict]:
    """Per-frame figures of a 3D result sequence (see the module docstring); a frame whose figures
    ``cache`` holds is not scored again."""
    cache = cache or OutputCache(None, [])
    # what every frame's figures share, hashed once
    source_part, target_part = mesh_parts(source_neutral), mesh_parts(target_neutral)
    made_of = cache.key("mesh metrics", source_part, source_landmarks, target_part, target_landmarks)
    keys = [
        cache.key(made_of, source, result, None if references is None else references[k])
        for k, (source, result) in enumerate(zip(source_frames, results, strict=True))
    ]
    rows = [cache.take_row(key) for key in keys]
    todo = [k for k, row in enumerate(rows) if row is None]
    if not todo:
        return rows
    source_tracker = Tracker.on(source_neutral, source_landmarks)
    target_tracker = Tracker.on(target_neutral, target_landmarks)
    source_rest = source_tracker.points(source_neutral.vertices)
    target_rest = target_tracker.points(target_neutral.vertices)
    size = face_height(target_rest)
    surface = SurfaceCheck(target_neutral, size, cache)
    # the source's own flips and intersections: a model's lids may fold as they close. They are the same
    # for every target of the capture (pymeshlab's intersection test is 48 ms a frame on ICT's face), so
    # they are kept by the source frame alone: a target added later takes them from the cache
    source_made_of = cache.key("source surface", source_part, source_landmarks)
    source_surface = None
    for k in todo:
        source, result = source_frames[k], results[k]
        src = landmark_figures(source_rest, source_tracker.points(source))
        out = landmark_figures(target_rest, target_tracker.points(result))
        row = {f"source_{key}": value for key, value in src.items()}
        row |= {f"target_{key}": value for key, value in out.items()}
        row["lid_difference"] = max(abs(out[f"lid_{eye}"] - src[f"lid_{eye}"]) for eye in LID_PAIRS)
        row["blink"] = min(src["lid_left"], src["lid_right"]) < BLINK_GAP
        source_key = cache.key(source_made_of, source)
        source_figures = cache.take_row(source_key)
        if source_figures is None:
            if source_surface is None:
                source_surface = SurfaceCheck(source_neutral, face_height(source_rest), cache)
            source_figures = source_surface(source)
            cache.keep_row(source_key, source_figures)
        row |= {f"source_{key}": value for key, value in source_figures.items() if key != "max_departure"}
        row |= surface(result)
        if references is not None:
            row |= reference_figures(target_neutral.vertices, result, references[k], size)
            truth = landmark_figures(target_rest, target_tracker.points(references[k]))
            row |= {f"reference_lid_{eye}": truth[f"lid_{eye}"] for eye in LID_PAIRS}
            row["lid_difference_to_reference"] = max(
                abs(out[f"lid_{eye}"] - truth[f"lid_{eye}"]) for eye in LID_PAIRS
            )
        rows[k] = row
        cache.keep_row(keys[k], row)
    return rows


def score_cache(folder: Path | None) -> OutputCache:
    """What keeps the figures of frames that did not change (core.output_cache): this module and the
    landmarks' closest points (core.landmarks, by Open3D) make them, with pymeshlab's self-intersections."""
    from stages.core import landmarks

    return OutputCache(folder, [__file__, landmarks.__file__], ("open3d", "pymeshlab"))


# -- 2D --------------------------------------------------------------------------------------------


def image_scores(result: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """PSNR (dB) and SSIM of the luminance inside ``mask``."""
    import cv2

    from stages.core.image_io import rgb_to_yuv

    a, b = rgb_to_yuv(result)[..., 0], rgb_to_yuv(truth)[..., 0]
    mse = float(((a - b)[mask] ** 2).mean())
    psnr = 10 * np.log10(1.0 / mse) if mse > 0 else float("inf")
    # OpenCV's SSIM constants assume 8-bit values
    ssim_map = cv2.quality.QualitySSIM_compute(255.0 * a.astype(np.float64), 255.0 * b.astype(np.float64))[1]
    return {"psnr": float(psnr), "ssim": float(np.asarray(ssim_map)[mask].mean())}


def photo_scores(result: np.ndarray, reference: np.ndarray, reference_landmarks, target_landmarks) -> dict:
    """Scores against a reference photo brought into the target's frame first.

    As the 2D stage aligns the expressive photo onto the neutral (a similarity
    over the points expressions leave in place), the reference is aligned onto
    the target the same way; the region scored is its face (the landmarks'
    hull, as the 2D stage's).
    """
    import cv2

    from stages.core.landmarks import still_alignment
    from stages.core.photo_landmarks import face_mask
    from stages.core.similarity import apply_transform

    matrix = still_alignment(reference_landmarks, target_landmarks)
    height, width = result.shape[:2]
    aligned = cv2.warpAffine(reference, matrix[:2], (width, height), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE)  # fmt: skip
    mask = face_mask(apply_transform(matrix, reference_landmarks), (height, width), margin=0)
    return image_scores(result, aligned, mask)


# -- summary and files -----------------------------------------------------------------------------


def summary(rows: list[dict]) -> dict:
    """The figures a table shows: pooled or worst over frames."""
    if not rows:
        return {}
    out: dict = {"frames": len(rows)}
    if "blink" not in rows[0]:  # photos: scores where there are references
        if "psnr" in rows[0]:
            out["psnr"] = float(np.mean([r["psnr"] for r in rows]))
            out["ssim"] = float(np.mean([r["ssim"] for r in rows]))
        return out
    blink = [r for r in rows if r["blink"]]
    out["blink_frames"] = len(blink)
    out["lid_difference_on_blinks"] = max((r["lid_difference"] for r in blink), default=None)
    out["lips_difference"] = max(abs(r["target_lips"] - r["source_lips"]) for r in rows)
    out["jaw_difference"] = max(abs(r["target_jaw"] - r["source_jaw"]) for r in rows)
    for key in ("flipped_faces", "collapsed_faces", "spikes", "new_self_intersections"):
        out[key] = max(r[key] for r in rows)
        out[f"source_{key}"] = max(r[f"source_{key}"] for r in rows)
    if "E <0.1%" in rows[0]:
        for name in BIN_NAMES:
            out[f"E {name}"] = float(np.mean([r[f"E {name}"] for r in rows]))
        out["reference_mean"] = float(np.mean([r["reference_mean"] for r in rows]))
        out["lid_difference_to_reference_on_blinks"] = max(
            (r["lid_difference_to_reference"] for r in blink), default=None
        )
        out["drift"] = max(r["drift"] for r in rows)
    return out


def write_outputs(
    rows: list[dict], names: list[str], info: dict, json_path: Path, csv_path: Path | None
) -> None:
    """The per-frame table, with the summary, as JSON and (given a path) as CSV; each written atomically."""
    named = [{"frame": name} | row for name, row in zip(names, rows, strict=True)]
    document = info | {"summary": summary(rows), "frames": named}
    write_json_atomically(json_path, document)
    if csv_path is not None:
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=list(named[0]) if named else ["frame"], lineterminator="\n")
        writer.writeheader()
        writer.writerows(named)
        write_text_atomically(csv_path, text.getvalue())


def main(argv: list[str] | None = None) -> int:
    from stages.core.image_io import ImageError, read_image
    from stages.core.landmarks import LandmarkError, read_landmarks

    parser = argparse.ArgumentParser(
        prog="python -m stages.evaluation.metrics", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--photos", action="store_true", help="2D: score result photos against references")
    parser.add_argument("--source-neutral", type=Path)
    parser.add_argument("--source-frames", nargs="*", type=Path, default=[])
    parser.add_argument("--source-landmarks", type=Path)
    parser.add_argument("--target-neutral", type=Path)
    parser.add_argument("--target-landmarks", type=Path)
    parser.add_argument(
        "--points", nargs="*", type=Path, default=[], help="3D: the transfer jobs' .npz files"
    )
    parser.add_argument("--results", nargs="*", type=Path, default=[], help="2D: the result photos")
    parser.add_argument(
        "--references", nargs="*", type=Path, default=[], help="a reference per frame, or none"
    )
    parser.add_argument("--label", default="{}", help="JSON object recorded with the figures (pair, method)")
    parser.add_argument(
        "--merge", nargs="+", type=Path, help="join these chunks' JSON outputs instead of scoring frames"
    )
    parser.add_argument("--out-json", required=True, type=Path)
    parser.add_argument("--out-csv", type=Path, help="the per-frame table as CSV too")
    parser.add_argument("--cache-dir", type=Path, help="3D: keeps the figures of frames that did not change")

    def work(args: argparse.Namespace) -> None:
        if not args.merge and not (args.target_neutral and args.target_landmarks):
            parser.error("--target-neutral and --target-landmarks are required unless --merge is given")
        info = json.loads(args.label)
        if args.merge:
            rows, names = [], []
            for path in args.merge:
                for row in json.loads(path.read_text())["frames"]:
                    names.append(row.pop("frame"))
                    rows.append(row)
        elif args.photos:
            from stages.core.photo_landmarks import landmarks_2d

            target_landmarks = read_landmarks(args.target_landmarks, dims=2).points
            names = [p.stem for p in args.results]
            rows = []
            for k, path in enumerate(args.results):
                row = {}
                if args.references:
                    reference = read_image(args.references[k])[0]
                    marks = landmarks_2d(args.references[k], reference).points
                    row = photo_scores(read_image(path)[0], reference, marks, target_landmarks)
                rows.append(row)
        else:
            from stages.core.frames import read_frames, read_points

            source = read_mesh(args.source_neutral)
            target = read_mesh(args.target_neutral)
            names, results = read_points(args.points)
            references = None
            if args.references:
                references = read_frames(target, args.references)
            rows = mesh_metrics(
                source,
                read_frames(source, args.source_frames),
                read_landmarks(args.source_landmarks).points,
                target,
                read_landmarks(args.target_landmarks).points,
                list(results),
                references,
                score_cache(args.cache_dir),
            )
        write_outputs(rows, names, info, args.out_json, args.out_csv)

    return run_stage(parser, argv, work, errors=(MeshError, ImageError, LandmarkError, ValueError))


if __name__ == "__main__":
    exit_now(main())
