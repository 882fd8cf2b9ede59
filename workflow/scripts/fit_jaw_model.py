"""Fit the model of how the skin slides over the jaw (stages/core/jaw_model.json): run once, by hand.

    python workflow/scripts/fit_jaw_model.py [--ict ../shared/data/ict-facekit]

ICT FaceKit's expressions move the skin and the lower teeth together, for any
identity. For twelve identity mixes (weights up to 1.2 in magnitude, seed 0)
and 22 expressions that open, close, shift or hold the jaw (jaw open at four
weights, left, right, forward, with the lips closed, with a smile, a smile
alone, a pucker, a funnel, ...), the features are the rigid motions of the
skin around the chin and the lower lip, and the answer the lower teeth's rigid
motion, all in the face's own axes (core.part_motion.JawFromSkin). The model
is their least-squares linear map. It is scored on nine other faces (the ICT
capture's actor and eight mixes, seed 1): the mean distance of the lower
teeth, moved by the model's motion, from where the expression puts them,
beside the chin's own rigid motion (what a skin-only source's jaw followed
before). The figures go into the file beside the coefficients.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from stages.core.files import write_json_atomically  # noqa: E402
from stages.core.landmarks import Landmarks  # noqa: E402
from stages.core.part_motion import JAW_REGIONS, JawFromSkin  # noqa: E402
from stages.core.parts import FaceAxes  # noqa: E402
from stages.datasets.ict_capture import ACTOR  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402

SKIN = np.arange(11248)  # the face region, head and neck: what a skin-only capture holds
LOWER_TEETH = np.arange(19247, 21451)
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


def identity_mixes(count: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    mixes = []
    for _ in range(count):
        chosen = rng.choice(10, 3, replace=False)
        mixes.append({f"identity{k:03d}": round(float(rng.uniform(-1.2, 1.2)), 3) for k in chosen})
    return mixes


def samples(kit: ICTFaceKit, identity: dict[str, float]):
    """(features (E, 12), the lower teeth's motion (E, 6), the face's reader, neutral, expressions)."""
    neutral = kit.vertices(identity=identity)
    landmarks = Landmarks(neutral[kit.info["idx_to_landmark_verts"]])
    jaw = JawFromSkin(neutral, SKIN, landmarks, FaceAxes.of(landmarks), coefficients=np.zeros((12, 6)))
    frames = np.stack([kit.vertices(identity=identity, expression=w) for w in EXPRESSIONS])
    teeth = JawFromSkin.__new__(JawFromSkin)  # the same terms, for the teeth's own rigid motion
    teeth.axes, teeth.centre = jaw.axes, jaw.centre
    teeth.regions, teeth.rest = [LOWER_TEETH], [jaw.axes.local(neutral[LOWER_TEETH])]
    return jaw.features(frames), teeth.features(frames), jaw, neutral, frames


def teeth_error(jaw: JawFromSkin, neutral: np.ndarray, frames: np.ndarray, coefficients) -> np.ndarray:
    """Per expression, the lower teeth's mean distance (cm) from where the expression puts them."""
    jaw.coefficients = coefficients
    motions = jaw.motions(neutral, frames)
    points = neutral[LOWER_TEETH]
    moved = points @ motions[:, :3, :3].transpose(0, 2, 1) + motions[:, None, :3, 3]
    return np.linalg.norm(moved - frames[:, LOWER_TEETH], axis=2).mean(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    args = parser.parse_args()
    kit = ICTFaceKit(args.ict)
    training = identity_mixes(12, seed=0)
    features, answers = [], []
    for identity in training:
        f, y, *_ = samples(kit, identity)
        features.append(f)
        answers.append(y)
    coefficients = np.linalg.lstsq(np.concatenate(features), np.concatenate(answers), rcond=None)[0]
    chin_alone = np.zeros((12, 6))
    chin_alone[:6] = np.eye(6)  # the chin's own rigid motion, as before the model
    held_out = {"the ICT capture's actor": ACTOR} | {
        f"mix {k + 1}": m for k, m in enumerate(identity_mixes(8, 1))
    }
    scores = []
    jaw_open = EXPRESSIONS.index({"jawOpen": 1.0})
    for name, identity in held_out.items():
        _, _, jaw, neutral, frames = samples(kit, identity)
        model, chin = (teeth_error(jaw, neutral, frames, c) for c in (coefficients, chin_alone))
        figures = {
            "jaw open: model": model[jaw_open],
            "jaw open: chin's rigid motion": chin[jaw_open],
            "every expression, mean: model": model.mean(),
            "every expression, worst: model": model.max(),
            "every expression, worst: chin's rigid motion": chin.max(),
        }
        scores.append(
            {"face": name, "identity": identity} | {k: round(float(v), 4) for k, v in figures.items()}
        )
        print(scores[-1])
    write_json_atomically(
        ROOT / "stages" / "core" / "jaw_model.json",
        {
            "what": "the lower jaw's rigid motion from the skin's (core.part_motion.JawFromSkin): answer = "
            "features @ coefficients, both as (rotation vector, displacement of the chin's centre) in the "
            "face's axes and eye distances; features: the skin around the chin, then the lower lip",
            "regions (iBUG 68)": [list(r) for r in JAW_REGIONS],
            "made by": "python workflow/scripts/fit_jaw_model.py (ICT FaceKit, MIT licence)",
            "training identities": training,
            "expressions": EXPRESSIONS,
            "held-out lower teeth error (cm)": scores,
            "coefficients": coefficients.round(10).tolist(),
        },
    )


if __name__ == "__main__":
    main()
