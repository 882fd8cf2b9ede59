"""Whole characters: ICT FaceKit's whole heads (17 pieces) as targets, each part against T + (S' - S).

    python benchmarks/bench_whole_head.py [--ict DIR] [--frames 300] [--population yes|no|only] [--out FILE]

First a population, through the workflow a user runs (``snakemake --cores 2
--config inputs=folders``, pictures off): eight whole heads of identity mixes
(weights up to 1.2 in magnitude), six on the model's own mesh and two whose
skin is remeshed (triangles, quads), each driven by one actor with every part
and by the same actor as skin only (face, head and neck), through six frames
(rest, jaw open, blink, look left, smile with brows, a mix); the folders are
``stages.datasets.ict_whole_heads``'s. Per source, target, frame and role: the
mean and largest error and the largest motion of what the reference keeps
still (below 0.01 cm); per frame: the largest error outside and inside the
face region, inside it with a perfect correspondence, the largest gap of
vertex pairs that coincide in the neutral, spikes and flipped faces (the
workflow's metrics) beside the source frame's and the reference's, the
reference's own and those of the same transfer with a perfect correspondence
(targets on the model's mesh) against the source frame's, as the goal counts
them (what no correspondence could meet; the same transfer's largest motion
of what the reference keeps still and its largest error outside the face
too), and the
whole head's self-intersecting triangles beside the reference's; and the
interior and the lids' parts of issue #30: on the jaw open the lower teeth's
mean error and the gums' and the mouth socket's mean error over their mean
motion, on the blink the eye sockets' and the lashes', each against the
reference and against the size-scaled reference (below); then each figure's
median and worst target against issue #30's goals. Beside the largest
error outside the face, the same against the reference scaled as an analogy
scales: T + r (S' - S), r the target's size over the source's (the scale of
the workflow's alignment of their landmarks). ICT's expression shapes are one
set of offsets for every identity (a target's own frames are T + (S' - S) to
1e-14 cm, measured on head_b and head_d), so the reference moves a larger
head's jaw as far as the actor's, while the transfer turns it by the same
angle, as VTC turns the skin around it: onto head_d, 1.12 times the actor's
size, lower teeth and gums that move 4.1 cm move 4.6 cm and err by 0.47 and
0.50 cm. A remeshed head's reference is the model's motion where each of its
vertices was made (its closest point on the model's skin), and at a mouth's
corner that point may lie on the other lip: the face region's largest error
of head_h_remeshed and head_i_remeshed on the jaw open (1.33 and 1.16 cm) is
such a vertex, whose reference moves 2.07 and 2.01 cm down where its
neighbours' move 0.68-1.33 and 0.75-1.24 cm and the result's 0.92 and 1.00.

Then one identity in detail, in one process. The target is one identity's
whole head on the model's own mesh: skin (face, head, mouth and eye sockets),
eyeballs, teeth, gums and tongue, lacrimal fluid, eye blend and occlusion
meshes and lashes. The source is another
identity, once as its face region only (a skin-only capture) and once as its
whole head (a source with parts). Per frame and part role: the mean distance
from the reference T + (S' - S) and the reference's own motion there, the
largest RMS distance of a rigid part from its best rigid motion; the same for
three pieces of the skin (the face region, and the mouth socket and eye
sockets that the cylinder cannot see); the largest gap that opens between
parts touching in the neutral; the triangles that intersect others (result
against reference), by pair of part groups where the result has more, and with
a perfect correspondence; and the front view of the mouth. Then the cost
per frame of a ``--frames`` performance (stages.datasets.ict_capture) onto the
whole head and onto the same person's face region alone, in the same run,
alternating, the median of three passes each.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.chain import Correspondence, correspond  # noqa: E402
from stages.core.cylinder import face_frame, hidden_vertices  # noqa: E402
from stages.core.landmarks import Landmarks, ray_casting_scene, shared_feature_points  # noqa: E402
from stages.core.mesh_io import Mesh  # noqa: E402
from stages.core.parts import detect_roles, find_parts, obj_face_names, weld_map  # noqa: E402
from stages.core.similarity import apply_transform, off_rigid, similarity_transform  # noqa: E402
from stages.core.vtc import frames_per_solve  # noqa: E402
from stages.datasets.ict_capture import ACTOR, TARGETS, performance_weights  # noqa: E402
from stages.datasets.ict_facekit import (  # noqa: E402
    EYE_SOCKET_VERTICES,
    FACE_REGION_VERTICES,
    MOUTH_SOCKET_VERTICES,
    ICTFaceKit,
)
from stages.datasets.ict_whole_heads import (  # noqa: E402
    CAPTURED_SKIN,
    CAPTURES,
    FRAMES,
    WholeHead,
    whole_head,
    write_captures,
    write_targets,
)
from stages.datasets.ict_whole_heads import TARGETS as WHOLE_HEADS  # noqa: E402
from stages.evaluation.metrics import entering_rigid_parts, self_intersecting  # noqa: E402
from stages.topology import correct_topology  # noqa: E402

EXPRESSIONS = {
    "jaw_open": {"jawOpen": 1.0},
    "lips_closed_jaw_open": {"jawOpen": 0.5, "mouthClose": 0.5},
    "blink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0},
    "smile_brows": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0, "browInnerUp_L": 1.0, "browInnerUp_R": 1.0},
}
ROLES = ("skin", "eyeball", "upper_teeth", "lower_teeth", "gums", "attached")
RIGID = ("eyeball", "upper_teeth", "lower_teeth")
EXCESS = 10  # triangles: a pair of part groups whose crossings exceed the reference's by more is listed
LIPS_DEPTH = 1.0  # cm: skin this close behind a tooth seen from the front is a lip it pokes through
SKIN_PIECES = {
    "face region": np.arange(FACE_REGION_VERTICES),
    "mouth socket": MOUTH_SOCKET_VERTICES,
    "eye sockets": EYE_SOCKET_VERTICES,
}


class Head:
    """A source onto the target head: the correspondence, the factored system and the part motion."""

    def __init__(self, kit, names, source, target, source_parts: bool, frames: int, perfect=False):
        """``perfect``: the true partners (:func:`same_numbers`) instead of the paper's correspondence, to
        see what the correspondence leaves."""
        marks = kit.info["idx_to_landmark_verts"]
        self.source, self.target = source, target
        source_landmarks, target_landmarks = (
            Landmarks(source.vertices[marks]),
            Landmarks(target.vertices[marks]),
        )
        if perfect:
            self.chain = same_numbers(source, source_landmarks, target, target_landmarks)
        else:
            self.chain = correspond(source, source_landmarks, target, target_landmarks)
        self.parts = detect_roles(target, find_parts(target, names), target_landmarks).parts
        own = detect_roles(source, find_parts(source, names), source_landmarks).parts if source_parts else []
        self.motion = self.chain.character_motion(target, self.parts, target_landmarks, source, own,
                                                  source_landmarks, names)  # fmt: skip
        self.retarget = self.chain.retargeter(target, frames=frames, face_names=names, motion=self.motion)

    def frames(self, source_frames: np.ndarray) -> np.ndarray:
        """The target's vertices per frame, in its own frame."""
        posed = np.asarray(self.retarget.frames(list(source_frames)))
        if self.motion is not None:  # a whole head: the skin was solved, its parts follow
            posed = self.motion.pose(posed, source_frames)
        return np.stack([self.chain.to_target_frame(p) for p in posed])


def same_numbers(source, source_landmarks, target, target_landmarks) -> Correspondence:
    """The paper's chain with each partner it finds replaced by the true one: the target vertex of the same
    number (ICT's identities share one topology; the source's vertices come first). The same vertices stay
    unmatched (those the cylinder cannot see), so the skin hidden from it moves as in the paper's chain."""
    on_source, on_target = shared_feature_points(source_landmarks, target_landmarks)
    to_source = similarity_transform(on_target, on_source)  # the paper's alignment, as correspond's
    frame = face_frame(source_landmarks)
    matched = ~hidden_vertices(source, frame)
    points = apply_transform(to_source, target.vertices[: source.n_vertices])
    reduced, kept = correct_topology(source, matched)
    return Correspondence(to_source, frame, matched, reduced, kept, reduced.with_vertices(points[kept]))


def front_hits(vertices: np.ndarray, triangles: np.ndarray, rays: np.ndarray):
    """Per ray, the triangle it meets first (-1 for none) and how far along (inf), by Open3D's ray casting."""
    from stages.core.open3d_lite import o3d

    scene = ray_casting_scene(Mesh(vertices, np.full(len(triangles), 3), triangles.ravel()))
    cast = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    hit = cast["primitive_ids"].numpy().astype(np.int64)  # before the -1: Open3D's ids are uint32
    return np.where(hit == scene.INVALID_ID, -1, hit), cast["t_hit"].numpy()


def mouth_rays(target, landmarks: np.ndarray, step: float) -> np.ndarray:
    """Rays looking along -z (the face looks along +z) through a grid over the mouth (iBUG 48-67)."""
    mouth = landmarks[48:68]
    low, high = mouth.min(0) - step * 4, mouth.max(0) + step * 4
    x, y = np.meshgrid(np.arange(low[0], high[0], step), np.arange(low[1], high[1], step))
    z = np.full(x.size, target.vertices[:, 2].max() + 1.0)
    origins = np.stack([x.ravel(), y.ravel(), z], 1)
    return np.column_stack([origins, np.tile([0.0, 0.0, -1.0], (len(origins), 1))])


def per_frame_seconds(head: Head, source_frames: np.ndarray) -> float:
    size = frames_per_solve(head.target.n_vertices)
    start = time.perf_counter()
    for first in range(0, len(source_frames), size):
        head.frames(source_frames[first : first + size])
    return (time.perf_counter() - start) / len(source_frames)


def crossing_groups(parts) -> dict[str, np.ndarray]:
    """The parts' vertices by role, the eyelashes apart from the other attached parts."""
    groups: dict[str, list[np.ndarray]] = {}
    for part in parts:
        name = "eyelashes" if part.name.startswith("M_EyeLashes") else part.role
        groups.setdefault(name, []).append(part.vertices)
    return {name: np.concatenate(vertices) for name, vertices in groups.items()}


def crossings_between(vertices: np.ndarray, triangles: np.ndarray, of_group: np.ndarray, names, welded):
    """Per pair of groups (a group with itself too), how many of their triangles cross one of the other's:
    the triangles crossing within both together, less those crossing within either alone; ``welded``: the
    neutral's weld map (self_intersecting)."""
    alone = {a: set(self_intersecting(vertices, triangles[of_group == a], welded).tolist()) for a in names}
    counts = {(a, a): len(alone[a]) for a in names}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            both = triangles[(of_group == a) | (of_group == b)]
            counts[(a, b)] = len(self_intersecting(vertices, both, welded)) - len(alone[a]) - len(alone[b])
    return counts


# --- whole heads of a population, through the workflow ----------------------------------------------

# Issue #30's goals for the interior and the lids' parts (above all from a skin-only source, whose frames
# have neither): per piece, on its frame, the mean error in cm or as a share of the mean motion there
INTERIOR = {  # figure: (frame, piece, whether as a share of the motion, goal)
    "jaw open: lower teeth, mean error": ("f1_jaw_open", "lower teeth", False, 0.2),
    "jaw open: gums, error over motion": ("f1_jaw_open", "gums", True, 0.15),
    "jaw open: mouth socket, error over motion": ("f1_jaw_open", "mouth socket", True, 0.15),
    "blink: eye sockets, error over motion": ("f2_blink", "eye sockets", True, 0.3),
    "blink: lashes, error over motion": ("f2_blink", "lashes", True, 0.15),
}
SCALED = " (size-scaled reference)"  # the same figure against T + r (S' - S)
SPEED_ROUNDS = 3
STILL_MOTION = 0.01  # cm: a vertex the reference moves less than this is kept still by the actor
GOALS = {  # figure: its goal (issue #30); the reference's own counts beside the source frame's, since a
    # skin-only source's frame has no gums or eye meshes, where the reference itself spikes and flips
    "still: largest motion": 0.05,
    "perfect correspondence: still: largest motion": 0.05,
    "outside the face: largest error": 0.5,
    "perfect correspondence: outside the face: largest error": 0.5,
    "outside the face: largest error against the size-scaled reference": 0.5,
    "inside the face: largest error over the perfect correspondence's": 0.1,
    "touching pairs: largest gap": 0.005,
    "spikes over the source frame's": 10,
    "flipped faces over the source frame's": 10,
    "the reference: spikes over the source frame's": 10,
    "the reference: flipped faces over the source frame's": 10,
    "perfect correspondence: spikes over the source frame's": 10,
    "perfect correspondence: flipped faces over the source frame's": 10,
    "spikes over the reference's": 10,
    "flipped faces over the reference's": 10,
    "self-intersecting triangles over the reference's": 0,
} | {name + scaled: goal for scaled in ("", SCALED) for name, (*_, goal) in INTERIOR.items()}


def run_workflow(captures: Path, targets: Path, results: Path, workdir: Path) -> float:
    """``snakemake --cores 2`` over the folders, as a user runs it; its seconds."""
    command = [sys.executable, "-m", "snakemake", "--cores", "2", "--snakefile", str(ROOT / "Snakefile"),
               "-d", str(workdir), "--config", "inputs=folders", f"captures_dir={captures}",
               f"targets_dir={targets}", f"results_dir={results}", "pictures=false"]  # fmt: skip
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"the workflow failed:\n{done.stderr[-4000:]}")
    return time.perf_counter() - start


def on_model_skin(head: WholeHead, model_skin: np.ndarray) -> np.ndarray:
    """(V,): the head's vertices on those vertices of the model's skin (a remeshed skin's: made on them
    alone)."""
    on = np.zeros(head.mesh.n_vertices, dtype=bool)
    if head.follows is None:
        on[model_skin] = True
        return on
    n_skin = head.follows.matrix.shape[0]
    made_on = head.follows.used[head.follows.matrix.indices].reshape(n_skin, -1)
    on[:n_skin] = np.isin(made_on, model_skin).all(1)
    return on


def face_region_of(head: WholeHead) -> np.ndarray:
    """(V,): the head's vertices on the model's face region."""
    return on_model_skin(head, np.arange(FACE_REGION_VERTICES))


def interior_pieces(head: WholeHead, parts) -> dict[str, np.ndarray]:
    """The head's vertices of each piece of INTERIOR."""

    def of_parts(chosen):
        return np.concatenate([p.vertices for p in parts if chosen(p)])

    return {
        "lower teeth": of_parts(lambda p: p.role == "lower_teeth"),
        "gums": of_parts(lambda p: p.role == "gums"),
        "mouth socket": np.flatnonzero(on_model_skin(head, MOUTH_SOCKET_VERTICES)),
        "eye sockets": np.flatnonzero(on_model_skin(head, EYE_SOCKET_VERTICES)),
        "lashes": of_parts(lambda p: p.name.startswith("M_EyeLashes")),
    }


def interior_figures(frame: str, pieces, result, reference, neutral) -> dict[str, float]:
    """INTERIOR's figures of one frame (result, reference and neutral: (V, 3))."""
    figures = {}
    for name, (on_frame, piece, as_share, _) in INTERIOR.items():
        if frame != on_frame:
            continue
        vertices = pieces[piece]
        error = np.linalg.norm(result[vertices] - reference[vertices], axis=1).mean()
        motion = np.linalg.norm(reference[vertices] - neutral[vertices], axis=1).mean()
        figures[name] = float(error / motion if as_share else error)
    return figures


def perfect_frames(kit, names, capture: str, identity, frames: np.ndarray) -> np.ndarray:
    """(F, V, 3): the same transfer with a perfect correspondence, the target's vertices per frame."""
    from stages.core.parts import sub_mesh

    head = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    whole = CAPTURES[capture]
    source = head if whole else sub_mesh(head, CAPTURED_SKIN)[0]
    target = kit.neutral.with_vertices(kit.vertices(identity=identity))
    return Head(kit, names, source, target, whole, len(frames), perfect=True).frames(frames)


def population(kit, figures: Figures, scratch: Path) -> None:
    """bench_whole_head over ICT whole heads (stages.datasets.ict_whole_heads), through the workflow."""
    from stages.core.frames import read_named_points
    from stages.core.landmarks import read_landmarks
    from stages.core.mesh_io import read_mesh
    from stages.core.parts import read_named_mesh, read_parts
    from stages.evaluation.metrics import SurfaceCheck, Tracker, face_height, self_intersecting

    captures, targets, results = scratch / "captures", scratch / "targets", scratch / "results"
    write_captures(kit, captures)
    write_targets(kit, targets)
    seconds = run_workflow(captures, targets, results, scratch / "workdir")
    figures.number("population: workflow seconds", round(seconds, 1))
    summary = figures.table(
        "population_summary",
        "Over the population, per source: each target's worst frame, the median and the worst of those over "
        "the targets, against the goal (issue #30)",
        ["source", "figure", "median target", "worst target", "which", "goal", "met on every target"],
    )
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    per_part = figures.table(
        "population_parts",
        "Whole heads of a population through the workflow: per source, target, frame and part role, the mean "
        f"and largest distance from T + (S' - S), and the largest motion of the vertices the reference moves "
        f"less than {STILL_MOTION} cm (cm)",
        ["source", "target", "frame", "role", "mean error", "largest error", "still: largest motion"],
    )
    per_frame = figures.table(
        "population_frames",
        "Whole heads of a population, per source, target and frame: the largest motion of what the actor "
        "keeps still, the largest error outside and inside the face region and inside it with a perfect "
        "correspondence (targets on the model's mesh), the largest gap of vertex pairs that coincide in the "
        "neutral (cm); spikes and flipped faces of the result and of the source frame (the workflow's "
        "metrics); the whole head's self-intersecting triangles (pymeshlab), the result's and the "
        "reference's",
        ["source", "target", "frame", "still: largest motion", "outside the face: largest error",
         "inside the face: largest error", "inside, perfect correspondence", "touching pairs: largest gap",
         "spikes", "source spikes", "reference spikes", "flipped faces", "source flipped faces",
         "reference flipped faces", "self-intersecting triangles", "reference self-intersecting"],
    )  # fmt: skip
    worst: dict[tuple[str, str], dict[str, float]] = {}  # (source, target): figure: worst over frames
    for capture in CAPTURES:
        source_frames = np.stack([kit.vertices(identity=ACTOR, expression=w) for w in FRAMES.values()])
        if not CAPTURES[capture]:
            source_frames = source_frames[:, CAPTURED_SKIN]
        for target_name, (identity, remeshing) in WHOLE_HEADS.items():
            pair = results / capture / target_name
            head = whole_head(kit, identity, remeshing)
            neutral, _ = read_named_mesh(targets / target_name / "neutral.obj")
            parts = read_parts(results / "targets" / target_name / "parts.json", neutral.n_vertices)
            frame_names, result = read_named_points(sorted((pair / "points").glob("*.npz")))
            assert frame_names == list(FRAMES), frame_names
            answers = targets / target_name / "reference" / capture
            reference = np.stack([read_mesh(answers / f"{f}.ply").vertices for f in FRAMES])
            metrics = {row["frame"]: row for row in json.loads((pair / "metrics.json").read_text())["frames"]}
            marks = read_landmarks(results / "targets" / target_name / "landmarks.json").points
            tracker = Tracker.on(neutral, marks)
            check = SurfaceCheck(neutral, face_height(tracker.points(neutral.vertices)))  # as the metrics
            size = np.linalg.norm(np.ptp(neutral.vertices, axis=0))
            touching = cKDTree(neutral.vertices).query_pairs(1e-7 * size, output_type="ndarray")
            inside = face_region_of(head)
            pieces = interior_pieces(head, parts)
            perfect, paired = [None] * len(FRAMES), None
            if remeshing is None:
                paired = perfect_frames(kit, names, capture, identity, source_frames)
                assert paired.shape == result.shape, (paired.shape, result.shape)
                face = np.flatnonzero(inside)
                perfect = [round(float(p), 3) for p in np.linalg.norm(paired[:, face] - reference[:, face],
                                                                       axis=2).max(1)]  # fmt: skip
            error = np.linalg.norm(result - reference, axis=2)
            # the target's size over the source's: the alignment the workflow made (its similarity's scale)
            size_ratio = 1.0 / json.loads((pair / "alignment.json").read_text())["scale"]
            scaled = neutral.vertices + size_ratio * (reference - neutral.vertices)
            scaled_error = np.linalg.norm(result - scaled, axis=2)
            motion = np.linalg.norm(result - neutral.vertices, axis=2)
            still = np.linalg.norm(reference - neutral.vertices, axis=2) < STILL_MOTION
            for k, frame in enumerate(FRAMES):
                # welded as the workflow's metrics weld it (SurfaceCheck)
                crossing = [
                    len(self_intersecting(v[k], check.triangles, check.welded)) for v in (result, reference)
                ]
                for role in sorted({p.role for p in parts}):
                    chosen = np.concatenate([p.vertices for p in parts if p.role == role])
                    kept = chosen[still[k][chosen]]
                    still_max = round(float(motion[k][kept].max()), 3) if len(kept) else None
                    errors = error[k][chosen]
                    per_part.append([capture, target_name, frame, role, round(float(errors.mean()), 4),
                                     round(float(errors.max()), 3), still_max])  # fmt: skip
                gap = np.linalg.norm(result[k][touching[:, 0]] - result[k][touching[:, 1]], axis=1)
                row = metrics[frame]
                answer = check.shape(reference[k])
                figures_of_frame = {
                    "still: largest motion": float(motion[k][still[k]].max()),
                    "outside the face: largest error": float(error[k][~inside].max()),
                    "outside the face: largest error against the size-scaled reference": float(
                        scaled_error[k][~inside].max()
                    ),
                    "inside the face: largest error": float(error[k][inside].max()),
                    "touching pairs: largest gap": float(gap.max()) if len(gap) else 0.0,
                    "spikes over the source frame's": row["spikes"] - row["source_spikes"],
                    "flipped faces over the source frame's": row["flipped_faces"]
                    - row["source_flipped_faces"],
                    "spikes over the reference's": row["spikes"] - answer["spikes"],
                    "flipped faces over the reference's": row["flipped_faces"] - answer["flipped_faces"],
                    "self-intersecting triangles over the reference's": crossing[0] - crossing[1],
                }
                # the same goal met by the exact answer, and by the transfer with a perfect correspondence:
                # what no correspondence can give
                figures_of_frame["the reference: spikes over the source frame's"] = (
                    answer["spikes"] - row["source_spikes"]
                )
                figures_of_frame["the reference: flipped faces over the source frame's"] = (
                    answer["flipped_faces"] - row["source_flipped_faces"]
                )
                if paired is not None:
                    exact = check.shape(paired[k])
                    figures_of_frame["perfect correspondence: still: largest motion"] = float(
                        np.linalg.norm(paired[k] - neutral.vertices, axis=1)[still[k]].max()
                    )
                    figures_of_frame["perfect correspondence: outside the face: largest error"] = float(
                        np.linalg.norm(paired[k] - reference[k], axis=1)[~inside].max()
                    )
                    figures_of_frame["perfect correspondence: spikes over the source frame's"] = (
                        exact["spikes"] - row["source_spikes"]
                    )
                    figures_of_frame["perfect correspondence: flipped faces over the source frame's"] = (
                        exact["flipped_faces"] - row["source_flipped_faces"]
                    )
                figures_of_frame |= interior_figures(frame, pieces, result[k], reference[k], neutral.vertices)
                scaled_interior = interior_figures(frame, pieces, result[k], scaled[k], neutral.vertices)
                figures_of_frame |= {name + SCALED: value for name, value in scaled_interior.items()}
                if perfect[k] is not None:
                    over = figures_of_frame["inside the face: largest error"] - perfect[k]
                    figures_of_frame["inside the face: largest error over the perfect correspondence's"] = (
                        over
                    )
                per_frame.append([capture, target_name, frame,
                                  *(round(figures_of_frame[f], 3) for f in (
                                      "still: largest motion", "outside the face: largest error",
                                      "inside the face: largest error")),
                                  perfect[k], f"{figures_of_frame['touching pairs: largest gap']:.1e}",
                                  row["spikes"], row["source_spikes"], answer["spikes"], row["flipped_faces"],
                                  row["source_flipped_faces"], answer["flipped_faces"],
                                  *crossing])  # fmt: skip
                mine = worst.setdefault((capture, target_name), {})
                for name, value in figures_of_frame.items():
                    mine[name] = max(mine.get(name, -np.inf), value)
    for capture in CAPTURES:
        for name, goal in GOALS.items():
            values = {t: w[name] for (c, t), w in worst.items() if c == capture and name in w}
            which = max(values, key=values.get)
            summary.append([capture, name, round(float(np.median(list(values.values()))), 4),
                            round(values[which], 4), which, goal, max(values.values()) <= goal])  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--frames", type=int, default=300, help="frames of the timed performance")
    parser.add_argument("--population", choices=["yes", "no", "only"], default="yes",
                        help="the population of whole heads through the workflow (some minutes)")  # fmt: skip
    add_out_argument(parser, "bench_whole_head")
    args = parser.parse_args()
    figures = Figures("bench_whole_head")
    kit = ICTFaceKit(args.ict)
    if args.population != "no":
        with tempfile.TemporaryDirectory(prefix="bench_whole_head_") as scratch:
            population(kit, figures, Path(scratch))
    if args.population == "only":
        figures.write(args.out)
        return
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    target = kit.neutral.with_vertices(kit.vertices(identity=TARGETS["ict_b"]))
    actor = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    reference = np.stack(
        [kit.vertices(identity=TARGETS["ict_b"], expression=w) for w in EXPRESSIONS.values()]
    )
    size = np.linalg.norm(np.ptp(target.vertices, axis=0))
    touching = cKDTree(target.vertices).query_pairs(1e-7 * size, output_type="ndarray")
    rows = figures.table(
        "parts",
        "Per frame and part role: mean distance from T + (S' - S), the reference's own motion, and the "
        "largest RMS distance of a rigid part from its best rigid motion (cm)",
        ["source", "frame", "role", "error", "reference motion", "error / motion", "off rigid"],
    )
    gaps = figures.table("touching", "Largest gap between parts touching in the neutral (cm)",
                         ["source", "pairs", "largest gap"])  # fmt: skip
    crossings = figures.table(
        "self_intersections",
        "Triangles of the whole head that intersect another: the neutral, the reference, the result without "
        "the collision pass, the result",
        ["source", "frame", "neutral", "reference", "result without the pass", "result"],
    )
    welded = weld_map(target)  # parts that touch by design meet at shared corners (self_intersecting)
    neutral_crossings = len(self_intersecting(target.vertices, target.triangles(), welded))
    by_parts = figures.table(
        "self_intersections_by_parts",
        f"Where the result crosses more than the reference: triangles of one group of parts crossing a "
        f"triangle of another (or of the same), for every pair and frame where the result's count exceeds "
        f"the reference's by more than {EXCESS}: the neutral, the reference, the result",
        ["source", "frame", "parts", "neutral", "reference", "result"],
    )
    perfect = figures.table(
        "perfect_correspondence",
        "What the correspondence leaves: the same transfer with a perfect correspondence (each partner the "
        "paper's chain finds replaced by the target's vertex of the same number, ICT's shared topology). "
        "Face region: mean distance from T + (S' - S) (cm); triangles crossing another, of the whole head "
        "and of the skin with itself",
        ["source", "frame", "face region", "face region, perfect", "crossing: reference", "result",
         "result, perfect", "skin with skin: reference", "result", "result, perfect"],
    )  # fmt: skip
    entering = figures.table(
        "entering_rigid_parts",
        "Skin, gum and attached-part vertices inside an eyeball or a tooth that lay outside it in the "
        "neutral: the reference, the result without the collision pass (core/contacts.py), the result",
        ["source", "frame", "reference", "result without the pass", "result"],
    )
    front = figures.table(
        "front_view",
        "Front view of the mouth (rays along -z every 0.02 cm): rays that meet the reference's skin first "
        "but an interior part (teeth, gums, tongue) of the result first, and of those, rays where the "
        f"result's own face lies less than {LIPS_DEPTH} cm behind that part (the part is through the lips)",
        ["source", "frame", "rays on the reference's skin", "interior where the reference shows skin",
         "interior through the lips"],
    )  # fmt: skip
    rays = mouth_rays(target, target.vertices[kit.info["idx_to_landmark_verts"]], 0.02)
    triangles_all = target.triangles()
    face_of_triangle = np.repeat(np.arange(target.n_faces), target.face_vertex_counts - 2)
    corner = target.face_vertex_indices[target.face_starts[face_of_triangle]]  # a vertex of each triangle
    for label, source, with_parts in (("skin only", kit.face_region(actor.vertices), False),
                                      ("whole head", actor, True)):  # fmt: skip
        frames = np.stack([kit.vertices(identity=ACTOR, expression=w)[: source.n_vertices]
                           for w in EXPRESSIONS.values()])  # fmt: skip
        head = Head(kit, names, source, target, with_parts, len(frames))
        result = head.frames(frames)
        for k, frame in enumerate(EXPRESSIONS):
            groups = {role: [p for p in head.parts if p.role == role] for role in ROLES}
            groups["eyelashes"] = [p for p in head.parts if p.name.startswith("M_EyeLashes")]
            for role, chosen in groups.items():
                vertices = np.concatenate([p.vertices for p in chosen])
                error = float(np.linalg.norm(result[k][vertices] - reference[k][vertices], axis=1).mean())
                moved = float(
                    np.linalg.norm(reference[k][vertices] - target.vertices[vertices], axis=1).mean()
                )
                rigid = None
                if role in RIGID:
                    rigid = max(off_rigid(target.vertices[p.vertices], result[k][p.vertices]) for p in chosen)
                ratio = error / moved if moved > 1e-3 else None
                ratio = None if ratio is None else round(ratio, 3)
                rigid = None if rigid is None else f"{rigid:.1e}"
                rows.append([label, frame, role, round(error, 4), round(moved, 4), ratio, rigid])
                print(
                    f"{label:10s} {frame:21s} {role:12s} error {error:.4f} motion {moved:.4f}",
                    file=sys.stderr,
                )
            # pieces of the skin: the face region, and the mouth bag and eye sockets the cylinder cannot see
            for piece, vertices in SKIN_PIECES.items():
                error = float(np.linalg.norm(result[k][vertices] - reference[k][vertices], axis=1).mean())
                moved = np.linalg.norm(reference[k][vertices] - target.vertices[vertices], axis=1).mean()
                ratio = round(error / moved, 3) if moved > 1e-3 else None
                rows.append([label, frame, piece, round(error, 4), round(float(moved), 4), ratio, None])
        contacts, head.motion.contacts = head.motion.contacts, []
        without_contacts = head.frames(frames)
        head.motion.contacts = contacts
        triangles = target.triangles()
        groups = crossing_groups(head.parts)
        group_of = np.empty(target.n_vertices, dtype=object)
        for name, vertices in groups.items():
            group_of[vertices] = name
        of_triangle, group_names = group_of[triangles[:, 0]], sorted(groups)
        in_neutral = crossings_between(target.vertices, triangles, of_triangle, group_names, welded)
        crossed = []  # per frame: (the whole head's, the skin's) crossing triangles, reference and result
        for k, frame in enumerate(EXPRESSIONS):
            compared = (reference[k], without_contacts[k], result[k])
            counts = [len(self_intersecting(v, triangles, welded)) for v in compared]
            crossings.append([label, frame, neutral_crossings, *counts])
            entering.append([label, frame] + [entering_rigid_parts(target, head.parts, v) for v in compared])
            in_reference, in_result = (crossings_between(v, triangles, of_triangle, group_names, welded)
                                       for v in (reference[k], result[k]))  # fmt: skip
            skin_crossed = (in_reference["skin", "skin"], in_result["skin", "skin"])
            crossed.append(((counts[0], counts[2]), skin_crossed))
            for pair, count in in_result.items():
                if count - in_reference[pair] > EXCESS:
                    pair_counts = [in_neutral[pair], in_reference[pair], count]
                    by_parts.append([label, frame, " / ".join(pair), *pair_counts])
        skin = np.zeros(target.n_vertices, dtype=bool)
        skin[np.concatenate([p.vertices for p in head.parts if p.role == "skin"])] = True
        interior = np.zeros(target.n_vertices, dtype=bool)
        inside_roles = ("upper_teeth", "lower_teeth", "gums", "tongue")
        interior[np.concatenate([p.vertices for p in head.parts if p.role in inside_roles])] = True
        lips_triangles = triangles_all[corner < FACE_REGION_VERTICES]  # not the mouth bag behind the gums
        for k, frame in enumerate(EXPRESSIONS):
            on_reference, _ = front_hits(reference[k], triangles_all, rays)
            on_result, depth = front_hits(result[k], triangles_all, rays)
            _, lips_depth = front_hits(result[k], lips_triangles, rays)
            lips = (on_reference >= 0) & skin[corner[np.maximum(on_reference, 0)]]
            inside = lips & (on_result >= 0) & interior[corner[np.maximum(on_result, 0)]]
            through = inside & (lips_depth - depth < LIPS_DEPTH)
            front.append([label, frame, int(lips.sum()), int(inside.sum()), int(through.sum())])
        paired = Head(kit, names, source, target, with_parts, len(frames), perfect=True).frames(frames)
        face_vertices = SKIN_PIECES["face region"]
        skin_triangles = triangles[of_triangle == "skin"]
        for k, frame in enumerate(EXPRESSIONS):
            errors = [float(np.linalg.norm(v[face_vertices] - reference[k][face_vertices], axis=1).mean())
                      for v in (result[k], paired[k])]  # fmt: skip
            everything, skin_only = crossed[k]  # the reference's and the result's, counted above
            everything += (len(self_intersecting(paired[k], triangles, welded)),)
            skin_only += (len(self_intersecting(paired[k], skin_triangles, welded)),)
            perfect.append([label, frame, *(round(e, 4) for e in errors), *everything, *skin_only])
        gap = float(np.linalg.norm(result[:, touching[:, 0]] - result[:, touching[:, 1]], axis=2).max())
        gaps.append([label, len(touching), f"{gap:.1e}"])
    # speed: a performance onto the whole head and onto the face region alone, same source
    source = kit.face_region(actor.vertices)
    performance = np.stack([kit.vertices(identity=ACTOR, expression=w)[: source.n_vertices]
                            for w in performance_weights(args.frames)])  # fmt: skip
    whole = Head(kit, names, source, target, False, args.frames)
    face = kit.face_region(target.vertices)
    face_only = Head(kit, None, source, face, False, args.frames)
    # alternating, the median of SPEED_ROUNDS each: one pass each read a ratio of 2.06 and 2.88 on two
    # runs whose results were the same (the face alone 4.3 and 3.1 ms per frame), the machine being noisy
    rounds = {"whole head": [], "face only": []}
    for _ in range(SPEED_ROUNDS):
        rounds["whole head"].append(per_frame_seconds(whole, performance))
        rounds["face only"].append(per_frame_seconds(face_only, performance))
    seconds = {name: float(np.median(times)) for name, times in rounds.items()}
    speed = figures.table("speed", f"Cost per frame of a {args.frames}-frame performance, in one run, "
                          f"alternating, the median of {SPEED_ROUNDS}",
                          ["target", "vertices", "ms per frame"])  # fmt: skip
    speed.append(["whole head", target.n_vertices, round(1000 * seconds["whole head"], 1)])
    speed.append(["face region only", face.n_vertices, round(1000 * seconds["face only"], 1)])
    figures.number("whole head / face only", round(seconds["whole head"] / seconds["face only"], 2))
    whole_ms, face_ms = 1000 * seconds["whole head"], 1000 * seconds["face only"]
    print(f"per frame: whole head {whole_ms:.1f} ms, face only {face_ms:.1f} ms")
    figures.write(args.out)


if __name__ == "__main__":
    main()
