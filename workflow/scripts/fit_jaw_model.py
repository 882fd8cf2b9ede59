"""Fit how the skin slides over the jaw, the gums' share of it and the throat's depth
(stages/core/jaw_model.json, gum_model.json): by hand.

    python workflow/scripts/fit_jaw_model.py [--ict ../shared/data/ict-facekit]

ICT FaceKit's expressions move the skin and the lower teeth together, for any
identity. For twelve identity mixes (weights up to 1.2 in magnitude, seed 0),
22 listed expressions that open, close, shift or hold the jaw (jaw open at four
weights, left, right, forward, with the lips closed, with a smile, a smile
alone, a pucker, a funnel, ...) and 60 random mixes of one to four of the
model's 53 expressions each, the features are the rigid motions of the skin
around the chin and around other landmarks (CANDIDATES), and the answer the
lower teeth's rigid motion, all in the face's own axes
(core.part_motion.JawFromSkin). A model is their least-squares linear map.
Each candidate is scored on nine other faces (the ICT capture's actor and
eight mixes, seed 1), the listed expressions and 60 other random mixes each:
the mean distance of the lower teeth, moved by the model's motion, from where
the expression puts them, beside the chin's own rigid motion (what a
skin-only source's jaw followed before). The candidate whose worst random mix
is least is kept; the figures go into the file beside its coefficients. (The
listed expressions alone fitted a model that a one-sided smile with the jaw
half open threw 4.4 cm off.)

The throat: on ICT's jaw open, gums below the bite stop moving with the jaw
some way behind the last teeth (the tongue's root); per training identity, the
depth behind the teeth that best splits those gums by their share of the
skull's motion (throat_depths), and its median (core.part_motion.skull_shares).

The gums: per vertex of ICT's gums and tongue, its share of the skull's motion
against the jaw's on a jaw open, the median over the training identities, at
its mean place in teeth units (gum_model; core.part_motion.gum_skull_shares).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from stages.core.files import write_json_atomically  # noqa: E402
from stages.core.landmarks import Landmarks  # noqa: E402
from stages.core.part_motion import GUM_BAND, JAW_LANDMARKS, JawFromSkin, motion_terms  # noqa: E402
from stages.core.parts import FaceAxes  # noqa: E402
from stages.core.similarity import similarity_transform  # noqa: E402
from stages.datasets.ict_capture import ACTOR  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402

SKIN = np.arange(11248)  # the face region, head and neck: what a skin-only capture holds
LOWER_TEETH = np.arange(19247, 21451)
TEETH = np.arange(17039, 21451)
GUMS = np.arange(14062, 17039)  # the gums and tongue
RANDOM_MIXES = 60  # per face, besides the listed expressions
CANDIDATES = {  # the skin read, the chin's always first (iBUG 68 points each region lies around)
    "chin": [JAW_LANDMARKS],
    "chin, lower lip": [JAW_LANDMARKS, (56, 57, 58)],
    "chin, jaw line": [JAW_LANDMARKS, (4, 5, 6), (10, 11, 12)],
}
EXPRESSIONS = (
    [{"jawOpen": w} for w in (0.25, 0.5, 0.75, 1.0)]
    + [{name: w} for name in ("jawLeft", "jawRight", "jawForward") for w in (0.5, 1.0)]
    + [
        {"jawOpen": 0.6, "mouthClose": 0.5},
        {"jawOpen": 0.8, "mouthSmile_L": 1.0, "mouthSmile_R": 1.0},
        {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0},
        {"mouthFunnel": 1.0},
        {"mouthPucker": 1.0},
        {"jawOpen": 0.5, "jawLeft": 0.5},
        {"mouthLowerDown_L": 1.0, "mouthLowerDown_R": 1.0},
        {"mouthRollLower": 1.0},
        {"mouthShrugLower": 1.0},
        {"jawOpen": 0.9, "mouthClose": 0.6},
        {"mouthStretch_L": 1.0, "mouthStretch_R": 1.0},
        {"jawOpen": 0.7, "mouthFunnel": 0.8},
    ]
)


def expression_mixes(kit: ICTFaceKit, count: int, seed: int) -> list[dict[str, float]]:
    """Random mixes of one to four of the model's expressions, weights up to 1: faces a capture makes."""
    rng = np.random.default_rng(seed)
    names = kit.expression_names
    mixes = []
    for _ in range(count):
        chosen = rng.choice(len(names), rng.integers(1, 5), replace=False)
        mixes.append({names[k]: round(float(rng.uniform(0.2, 1.0)), 3) for k in chosen})
    return mixes


def identity_mixes(count: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    mixes = []
    for _ in range(count):
        chosen = rng.choice(10, 3, replace=False)
        mixes.append({f"identity{k:03d}": round(float(rng.uniform(-1.2, 1.2)), 3) for k in chosen})
    return mixes


def samples(kit: ICTFaceKit, identity: dict[str, float], expressions, regions):
    """(features (E, 6 per region), the lower teeth's motion (E, 6), the jaw reader, neutral, frames)."""
    neutral = kit.vertices(identity=identity)
    landmarks = Landmarks(neutral[kit.info["idx_to_landmark_verts"]])
    unfitted = {"regions": regions, "coefficients": np.zeros((6 * len(regions), 6))}
    jaw = JawFromSkin(neutral, SKIN, landmarks, FaceAxes.of(landmarks), unfitted)
    frames = np.stack([kit.vertices(identity=identity, expression=w) for w in expressions])
    rest = jaw.axes.local(neutral[LOWER_TEETH])  # the teeth's own rigid motion, in the same terms
    teeth = motion_terms(jaw.axes, jaw.centre, rest, frames[:, LOWER_TEETH])
    return jaw.features(frames), teeth, jaw, neutral, frames


def teeth_error(jaw: JawFromSkin, neutral: np.ndarray, frames: np.ndarray, coefficients) -> np.ndarray:
    """Per expression, the lower teeth's mean distance (cm) from where the expression puts them."""
    jaw.coefficients = coefficients
    motions = jaw.motions(neutral, frames)
    points = neutral[LOWER_TEETH]
    moved = points @ motions[:, :3, :3].transpose(0, 2, 1) + motions[:, None, :3, 3]
    return np.linalg.norm(moved - frames[:, LOWER_TEETH], axis=2).mean(1)


def fit(kit: ICTFaceKit, training, regions) -> np.ndarray:
    features, answers = [], []
    for k, identity in enumerate(training):
        expressions = EXPRESSIONS + expression_mixes(kit, RANDOM_MIXES, seed=k)
        f, y, *_ = samples(kit, identity, expressions, regions)
        features.append(f)
        answers.append(y)
    return np.linalg.lstsq(np.concatenate(features), np.concatenate(answers), rcond=None)[0]


def scores(kit: ICTFaceKit, held_out: dict, regions, coefficients) -> list[dict]:
    chin_alone = np.zeros_like(coefficients)
    chin_alone[:6] = np.eye(6)  # the chin's own rigid motion, as before the model
    jaw_open = EXPRESSIONS.index({"jawOpen": 1.0})
    rows = []
    for k, (name, identity) in enumerate(held_out.items()):
        expressions = EXPRESSIONS + expression_mixes(kit, RANDOM_MIXES, seed=100 + k)
        _, _, jaw, neutral, frames = samples(kit, identity, expressions, regions)
        model, chin = (teeth_error(jaw, neutral, frames, c) for c in (coefficients, chin_alone))
        figures = {
            "jaw open: model": model[jaw_open],
            "jaw open: chin's rigid motion": chin[jaw_open],
            "listed expressions, worst: model": model[: len(EXPRESSIONS)].max(),
            "listed expressions, worst: chin's rigid motion": chin[: len(EXPRESSIONS)].max(),
            "random mixes, mean: model": model[len(EXPRESSIONS) :].mean(),
            "random mixes, worst: model": model[len(EXPRESSIONS) :].max(),
            "random mixes, worst: chin's rigid motion": chin[len(EXPRESSIONS) :].max(),
        }
        rows.append(
            {"face": name, "identity": identity} | {k: round(float(v), 4) for k, v in figures.items()}
        )
    return rows


@dataclass
class JawOpenGums:
    """One training identity's gums and tongue on ICT's jaw open: the face's axes, the bite, the teeth in
    those axes, the gums' neutral, and each gum vertex's least-squares share of the skull's motion against
    the jaw's (the lower teeth's rigid motion), unclipped."""

    axes: FaceAxes
    bite: float
    teeth: np.ndarray
    rest: np.ndarray
    share: np.ndarray


def jaw_open_gums(kit: ICTFaceKit, training) -> list[JawOpenGums]:
    """:class:`JawOpenGums` of each training identity (what throat_depths and gum_model fit)."""
    from stages.core.mesh_io import Mesh
    from stages.core.parts import detect_roles, find_parts, obj_face_names
    from stages.retarget import bite_of

    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    found = []
    for identity in training:
        neutral = kit.vertices(identity=identity)
        landmarks = Landmarks(neutral[kit.info["idx_to_landmark_verts"]])
        axes = FaceAxes.of(landmarks)
        mesh = Mesh(neutral, kit.neutral.face_vertex_counts, kit.neutral.face_vertex_indices)
        bite = bite_of(mesh, detect_roles(mesh, find_parts(mesh, names), landmarks).parts, axes, landmarks)
        opened = kit.vertices(identity=identity, expression={"jawOpen": 1.0})
        jaw = similarity_transform(neutral[LOWER_TEETH], opened[LOWER_TEETH], scale=False)
        rest, moved = neutral[GUMS], opened[GUMS]
        with_jaw = rest @ jaw[:3, :3].T + jaw[:3, 3]
        away = rest - with_jaw
        share = ((moved - with_jaw) * away).sum(1) / np.maximum((away * away).sum(1), 1e-12)
        found.append(JawOpenGums(axes, bite, axes.local(neutral[TEETH]), rest, share))
    return found


def throat_depths(samples: list[JawOpenGums]) -> list[float]:
    """Per identity, how far behind its teeth (eye distances) ICT's gums below the bite stop moving with
    the jaw on a jaw open (core.part_motion.skull_shares): the depth that best splits those below the
    bite with a share of the skull's motion over a half from those under it."""
    depths = []
    for sample in samples:
        local = sample.axes.local(sample.rest)
        below = local[:, 1] < sample.bite - GUM_BAND
        behind = sample.teeth[:, 2].min() - local[below, 2]
        still = sample.share[below] > 0.5
        candidates = np.sort(behind)
        wrong = [((behind > d) != still).sum() for d in candidates]
        depths.append(round(float(candidates[int(np.argmin(wrong))]), 4))
    return depths


def gum_model(samples: list[JawOpenGums], training) -> dict:
    """ICT's gums and tongue in teeth units (core.part_motion.teeth_frame), the mean over the training
    identities, and each vertex's median share of the skull's motion on a jaw open, clipped to [0, 1]."""
    from stages.core.part_motion import teeth_frame

    points, shares = [], []
    for sample in samples:
        origin, width = teeth_frame(sample.teeth, sample.bite)
        points.append((sample.axes.local(sample.rest) - origin) / width)
        shares.append(np.clip(sample.share, 0.0, 1.0))
    rows = np.column_stack([np.mean(points, axis=0).round(4), np.median(shares, axis=0).round(3)])
    return {
        "what": "ICT's gums and tongue in teeth units (core.part_motion.gum_skull_shares), one row per "
        "vertex: its mean place over the training identities (right, up, front) and its median share of "
        "the skull's motion on a jaw open",
        "made by": "python workflow/scripts/fit_jaw_model.py (ICT FaceKit, MIT licence)",
        "training identities": training,
        "points and skull shares": rows.tolist(),
    }


def write_gum_model(path: Path, model: dict) -> None:
    """The gum model as JSON with one row per line: some 3,000 rows, readable and diffable by hand."""
    from stages.core.files import write_text_atomically

    head = {k: v for k, v in model.items() if k != "points and skull shares"}
    rows = ",\n  ".join(json.dumps(row) for row in model["points and skull shares"])
    text = json.dumps(head, indent=1)[:-2] + ',\n "points and skull shares": [\n  ' + rows + "\n ]\n}\n"
    json.loads(text)  # what is written must read back
    write_text_atomically(path, text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    args = parser.parse_args()
    kit = ICTFaceKit(args.ict)
    training = identity_mixes(12, seed=0)
    held_out = {"the ICT capture's actor": ACTOR} | {
        f"mix {k + 1}": m for k, m in enumerate(identity_mixes(8, 1))
    }
    found = {}
    for label, regions in CANDIDATES.items():
        coefficients = fit(kit, training, regions)
        rows = scores(kit, held_out, regions, coefficients)
        worst = max(r["random mixes, worst: model"] for r in rows)
        found[label] = (worst, regions, coefficients, rows)
        print(label, "worst over random mixes", worst, "jaw open", [r["jaw open: model"] for r in rows])
    samples = jaw_open_gums(kit, training)
    write_gum_model(ROOT / "stages" / "core" / "gum_model.json", gum_model(samples, training))
    throat = throat_depths(samples)
    print("throat depths", throat)
    label = min(found, key=lambda k: found[k][0])
    _, regions, coefficients, rows = found[label]
    write_json_atomically(
        ROOT / "stages" / "core" / "jaw_model.json",
        {
            "what": "the lower jaw's rigid motion from the skin's (core.part_motion.JawFromSkin): answer = "
            "features @ coefficients, both as (rotation vector, displacement of the chin's centre) in the "
            "face's axes and eye distances; features: the skin around each region, the chin's first",
            "made by": "python workflow/scripts/fit_jaw_model.py (ICT FaceKit, MIT licence)",
            "regions": [list(r) for r in regions],
            "chosen of": {
                k: {"regions": [list(r) for r in v[1]], "random mixes, worst (cm)": v[0]}
                for k, v in found.items()
            },  # fmt: skip
            "training identities": training,
            "expressions": EXPRESSIONS,
            f"and per identity {RANDOM_MIXES} random mixes of one to four expressions": "seeds 0-11",
            "held-out lower teeth error (cm)": rows,
            "coefficients": coefficients.round(10).tolist(),
            "throat": {
                "what": "how far behind the teeth (eye distances) the gums and the skin hidden below the "
                "bite move with the skull (core.part_motion.skull_shares): the median over the training "
                "identities of where ICT's jaw open stops moving its gums",
                "behind the teeth": float(np.median(throat)),
                "per training identity": throat,
            },
        },
    )


if __name__ == "__main__":
    main()
