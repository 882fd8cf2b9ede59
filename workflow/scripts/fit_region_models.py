"""Fit how the lids' parts, the eye sockets and the mouth socket move with the
visible skin around them (stages/core/lid_model.json, mouth_model.json;
core.part_motion.SkinModel): by hand.

    python workflow/scripts/fit_region_models.py [--ict ../shared/data/ict-facekit]

ICT FaceKit's expressions move the skin, the lashes, the eye meshes (lacrimal
fluid, eye blend, eye occlusion) and the sockets together, for any identity.
Each model is taken in its region's units (core.part_motion.region_units): the
lid model about each eye, both eyes as the left one, so that one model serves
both and is fitted on both; the mouth model about the mouth.

- The points: ICT's parts and hidden skin of the region (for the eyes, the left
  eye's, within 0.45 eye distances of its middle), at their mean place over the
  training identities (and both eyes); the right eye's vertices are matched to
  the left's by their mirror image. Each carries its sheet (core.parts.sheets: a
  lash strip), -1 on skin.
- The handles: ICT's visible face skin within the region's radius of its middle
  (every second vertex for the mouth, which is larger).
- The samples: for twelve identity mixes (weights up to 1.2 in magnitude, seed 0,
  the jaw model's), the region's listed expressions and 60 random mixes of one to
  four of the model's 53 expressions each.
- The model: the handles' displacements projected onto their first principal
  directions over the samples (16), and each point's displacement their
  least-squares linear map.

Each is scored on nine other faces (the ICT capture's actor and eight mixes,
seed 1) through core.part_motion.SkinModel itself, on the reference's own skin:
per part, the mean distance from where the expression puts it over its mean
motion (in cm where ICT keeps it still), on the region's scored expressions and
over 20 random mixes with one of them in each.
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

from fit_jaw_model import EXPRESSIONS as JAW_EXPRESSIONS  # noqa: E402
from fit_jaw_model import LOWER_TEETH, expression_mixes, identity_mixes  # noqa: E402

from stages.core.mesh_io import Mesh  # noqa: E402
from stages.core.part_motion import JAW_TERMS, REGION_SIDES, jaw_terms, region_units  # noqa: E402
from stages.core.similarity import rigid_motions  # noqa: E402
from stages.datasets.ict_capture import ACTOR, landmarks_of  # noqa: E402
from stages.datasets.ict_facekit import (  # noqa: E402
    EYE_SOCKET_VERTICES,
    FACE_REGION_VERTICES,
    MOUTH_SOCKET_VERTICES,
    ICTFaceKit,
)

FACE = np.arange(FACE_REGION_VERTICES)
EYE_EXPRESSIONS = (
    [{f"eyeBlink_{s}": w} for s in "LR" for w in (0.25, 0.5, 0.75, 1.0)]
    + [{"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}, {"eyeBlink_L": 0.5, "eyeBlink_R": 0.5}]
    + [{f"{name}_{s}": 1.0} for name in ("eyeSquint", "eyeWide", "eyeLookUp", "eyeLookDown",
                                         "eyeLookIn", "eyeLookOut", "cheekSquint", "browDown")
       for s in "LR"]
    + [{"eyeBlink_L": 1.0, "eyeBlink_R": 1.0, "eyeLookUp_L": 0.5, "eyeLookUp_R": 0.5}]
)  # fmt: skip


@dataclass
class Region:
    """One model: its region (core.part_motion.REGION_SIDES), how many principal directions of the
    handles' motion it keeps, ICT's parts and hidden skin it moves (name: vertices of both sides), how far
    from the region's middle its points and handles lie (eye distances; None: all), the handles kept
    (every ``handle_stride``-th), its listed expressions and those scored."""

    region: str
    basis_size: int
    parts: dict[str, np.ndarray]
    skin: dict[str, np.ndarray]
    point_radius: float | None
    handle_radius: float
    handle_stride: int
    expressions: list[dict]
    scored: dict[str, dict]
    jaw: bool = False  # whether each point's motion takes the jaw's too (core.part_motion.jaw_terms)
    seen_handles: bool = False  # handles only on skin the cylinder sees (face_hidden)


REGIONS = {
    "lid_model.json": Region(
        "eyes",
        16,  # 8-24 tried on ict_b from a skin-only source: the blink alike
        {  # ICT's lid parts (its README's vertex ranges, both eyes)
            "lacrimal fluid": np.arange(24591, 24999),
            "eye blend": np.arange(24999, 25047),
            "eye occlusion": np.arange(25047, 25351),
            "eyelashes": np.arange(25351, 26719),
        },
        {"eye sockets": EYE_SOCKET_VERTICES},
        0.45,  # every lid part and eye socket vertex of one eye
        0.32,  # the lids and brows, short of the other eye
        1,
        EYE_EXPRESSIONS,
        {"blink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}},
    ),
    "mouth_model.json": Region(
        "mouth",
        16,  # ict_b from a skin-only source, the socket on a jaw open and a smile: 8, 24 % and 15 % off;
        # 12, 23 % and 15 %; 16, 29 % and 10 % (used while the jaw is near closed: core.part_motion)
        {},
        {"mouth socket": MOUTH_SOCKET_VERTICES},
        None,
        0.35,  # the lips, the chin and the cheeks beside them (0.5: the jaw open 21 % off, not 20)
        2,  # 791 of 1,582: a smaller file, the same fit
        list(JAW_EXPRESSIONS),
        {"smile": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0}, "jaw open": {"jawOpen": 1.0}},
    ),
    "mouth_open_model.json": Region(  # the mouth model's points and handles, and the jaw's terms
        "mouth",
        8,  # bench_whole_head's six heads on the model's mesh, skin-only source, the socket on a jaw open
        # (median, worst head): 8, 13.6 % and 16.7 % off; 12, 14.3 % and 21.1 %; 16, 16.2 % and 22.5 %,
        # and the worst head's socket folded on 67 and 78 faces against 12
        {},
        {"mouth socket": MOUTH_SOCKET_VERTICES},
        None,
        0.35,
        2,
        list(JAW_EXPRESSIONS),
        {"smile": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0}, "jaw open": {"jawOpen": 1.0}},
        jaw=True,
        # on skin the cylinder sees, which VTC moves: with handles on the inner lips too, which a target's
        # handles cannot bind to, the socket was 44 % of its motion off on ict_b's jaw open, not 18 %
        seen_handles=True,
    ),
}


def in_units(kit: ICTFaceKit, vertices: np.ndarray, region: str, side: int) -> np.ndarray:
    origin, matrix = region_units(landmarks_of(kit, kit.neutral.with_vertices(vertices)), region, side)
    return (vertices - origin) @ matrix.T


def face_hidden(kit: ICTFaceKit, vertices: np.ndarray) -> np.ndarray:
    """Per face region vertex, whether the cylinder cannot see it (the inner lips, the nostrils): skin
    that VTC does not move, so no handle lies there (a target's handles bind to the skin it sees,
    core.part_motion.PartMotion)."""
    from stages.core.cylinder import face_frame, hidden_vertices

    frame = face_frame(landmarks_of(kit, kit.neutral.with_vertices(vertices)))
    return hidden_vertices(kit.face_region(vertices), frame)


def seen_skin(kit: ICTFaceKit, mesh: Mesh) -> Mesh:
    """The face region's faces that touch no hidden vertex (:func:`face_hidden`), as the handles' skin."""
    from stages.core.part_motion import faces_touching, skin_of

    touches = faces_touching(mesh, np.flatnonzero(face_hidden(kit, mesh.vertices)))
    first = mesh.face_vertex_indices[mesh.face_starts]
    return skin_of(mesh, np.flatnonzero((first < FACE_REGION_VERTICES) & ~touches))


def chosen_vertices(kit: ICTFaceKit, model: Region) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Per side, its (points, handles) as ICT vertices; a mirrored side's in the order of the first side's
    mirror images."""
    from scipy.spatial import cKDTree

    neutral = kit.neutral.vertices
    sides = REGION_SIDES[model.region]
    first = in_units(kit, neutral, model.region, sides[-1])
    every = np.concatenate([*model.parts.values(), *model.skin.values()])
    points = every
    if model.point_radius is not None:
        points = every[np.linalg.norm(first[every], axis=1) < model.point_radius]
    skin = FACE[~face_hidden(kit, neutral)] if model.seen_handles else FACE
    handles = skin[np.linalg.norm(first[skin], axis=1) < model.handle_radius][:: model.handle_stride]
    chosen = {sides[-1]: (points, handles)}
    for side in sides[:-1]:
        other = in_units(kit, neutral, model.region, side)
        mirrored = []
        for ours, among in ((points, every), (handles, FACE)):
            distance, nearest = cKDTree(other[among]).query(first[ours])
            print(f"mirror images: {len(ours)} vertices, farthest {distance.max():.4f} eye distances")
            mirrored.append(among[nearest])
        chosen[side] = (mirrored[0], mirrored[1])
    return chosen


def sheet_ids(kit: ICTFaceKit, model: Region, points: np.ndarray) -> np.ndarray:
    """Per model point (ICT vertices), the ICT sheet it lies on (core.parts.sheets: a lash strip, one piece
    of an eye mesh), numbered over the parts; -1 on skin."""
    from stages.core.parts import sheets, sub_mesh

    ids = np.full(len(points), -1)
    first = 0
    for vertices in model.parts.values():
        own = np.flatnonzero(np.isin(points, vertices))
        for piece in sheets(sub_mesh(kit.neutral, points[own])[0]):
            ids[own[piece]] = first
            first += 1
    return ids


def jaw_motions(neutral: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(N, 4, 4): ICT's lower teeth's rigid motion per frame (its skull stays)."""
    return rigid_motions(neutral[LOWER_TEETH], frames[:, LOWER_TEETH])


def fit(kit: ICTFaceKit, model: Region, training: list[dict], chosen) -> dict:
    offsets, answers, jaws, point_places, handle_places = [], [], [], [], []
    for k, identity in enumerate(training):
        neutral = kit.vertices(identity=identity)
        expressions = model.expressions + expression_mixes(kit, 60, seed=k)
        frames = np.stack([kit.vertices(identity=identity, expression=w) for w in expressions])
        for side, (points, handles) in chosen.items():
            origin, matrix = region_units(
                landmarks_of(kit, kit.neutral.with_vertices(neutral)), model.region, side
            )
            point_places.append((neutral[points] - origin) @ matrix.T)
            handle_places.append((neutral[handles] - origin) @ matrix.T)
            for frame in frames:
                offsets.append(((frame[handles] - neutral[handles]) @ matrix.T).ravel())
                answers.append(((frame[points] - neutral[points]) @ matrix.T).ravel())
            if model.jaw:
                jaws.append(jaw_terms(jaw_motions(neutral, frames), origin, matrix))
    offsets, answers = np.array(offsets), np.array(answers)
    _, singular, directions = np.linalg.svd(offsets, full_matrices=False)
    size = model.basis_size
    basis = directions[:size].T  # (3 handles, size)
    terms = offsets @ basis
    if model.jaw:
        terms = np.concatenate([terms, np.concatenate(jaws)], axis=1)
    maps = np.linalg.lstsq(terms, answers, rcond=None)[0]  # (terms, 3 points)
    kept = float((singular[:size] ** 2).sum() / (singular**2).sum())
    print(f"{len(offsets)} samples; the basis keeps {kept:.4f} of the handles' motion")
    width = terms.shape[1]
    per_point = maps.reshape(width, -1, 3).transpose(1, 0, 2).reshape(-1, 3 * width)
    sheet = sheet_ids(kit, model, chosen[REGION_SIDES[model.region][-1]][0])
    point_rows = np.column_stack([np.mean(point_places, axis=0), sheet, per_point])
    handle_rows = np.column_stack([np.mean(handle_places, axis=0), basis.reshape(-1, 3 * size)])
    return {"points": point_rows, "handles": handle_rows, "kept": kept, "samples": len(offsets)}


def scores(kit: ICTFaceKit, name: str, model: Region, held_out: dict) -> list[dict]:
    """Per held-out face, per part: the model's mean error over the part's mean motion, through
    core.part_motion.SkinModel on the reference's own skin."""
    from stages.core.part_motion import LID_SKIN_REACH, MOUTH_SKIN_REACH, SkinModel, skin_of

    reach = {"eyes": LID_SKIN_REACH, "mouth": MOUTH_SKIN_REACH}[model.region]
    first = next(iter(model.scored.values()))
    mixes = [m | first for m in expression_mixes(kit, 20, seed=7)]
    rows = []
    for face, identity in held_out.items():
        neutral = kit.vertices(identity=identity)
        mesh = Mesh(neutral, kit.neutral.face_vertex_counts, kit.neutral.face_vertex_indices)
        if model.seen_handles:
            skin = seen_skin(kit, mesh)
        else:
            skin = skin_of(
                mesh, np.flatnonzero(mesh.face_vertex_indices[mesh.face_starts] < FACE_REGION_VERTICES)
            )
        hidden = np.concatenate(list(model.skin.values()))
        moved = SkinModel(name, neutral, mesh, landmarks_of(kit, mesh), skin, list(model.parts.values()),
                          hidden, reach)  # fmt: skip
        row = {"face": face, "identity": identity}
        for label, expressions in [*((k, [w]) for k, w in model.scored.items()), ("random mixes", mixes)]:
            frames = np.stack([kit.vertices(identity=identity, expression=w) for w in expressions])
            skull = np.repeat(np.eye(4)[None], len(frames), axis=0)
            posed = moved.pose(frames, skull, jaw_motions(neutral, frames))
            for part, vertices in (model.parts | model.skin).items():
                columns = np.flatnonzero(np.isin(moved.vertices, vertices))
                truth = frames[:, moved.vertices[columns]]
                error = np.linalg.norm(posed[:, columns] - truth, axis=2).mean()
                motion = np.linalg.norm(truth - neutral[moved.vertices[columns]], axis=2).mean()
                still = motion < 1e-3  # ICT keeps its eye blend still: its error in cm
                row[f"{label}: {part}" + (" (cm)" if still else "")] = round(
                    float(error if still else error / motion), 4
                )
        rows.append(row)
        print(face, {k: v for k, v in row.items() if not k.startswith(("identity", "random"))})
    return rows


def write_model(path: Path, model: dict) -> None:
    """A region model as JSON with one row per line: readable and diffable by hand."""
    from stages.core.files import write_text_atomically

    def numbers(row):
        return "[" + ", ".join(f"{v:.4g}" for v in row) + "]"

    tables = ("handles", "points")
    head = json.dumps({k: v for k, v in model.items() if k not in tables}, indent=1)[:-2]
    bodies = [f'"{t}": [\n  ' + ",\n  ".join(numbers(r) for r in model[t]) + "\n ]" for t in tables]
    text = head + ",\n " + ",\n ".join(bodies) + "\n}\n"
    json.loads(text)  # what is written must read back
    write_text_atomically(path, text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("models", nargs="*", default=list(REGIONS), help="which to fit (default: all)")
    args = parser.parse_args()
    kit = ICTFaceKit(args.ict)
    training = identity_mixes(12, seed=0)
    held_out = {"the ICT capture's actor": ACTOR} | {
        f"mix {k + 1}": m for k, m in enumerate(identity_mixes(8, 1))
    }
    for name in args.models:
        region = REGIONS[name]
        print(name)
        fitted = fit(kit, region, training, chosen := chosen_vertices(kit, region))
        model = {
            "what": "a region's parts and hidden skin from the visible skin around them "
            "(core.part_motion.SkinModel), in the region's units (core.part_motion.region_units). handles: "
            "a skin point's place, then its x, y, z rows of the basis (basis size numbers each); the "
            "handles' offsets @ the basis give the projections. points: a point's place, its sheet (ICT's "
            "piece: a lash strip; -1 on skin), then its map (basis size, then jaw terms, rows of x, y, z): "
            "its displacement = (the projections, then core.part_motion.jaw_terms) @ the map",
            "made by": "python workflow/scripts/fit_region_models.py (ICT FaceKit, MIT licence)",
            "region": region.region,
            "basis size": region.basis_size,
            "basis keeps of the handles' motion": round(fitted["kept"], 4),
            **({"jaw terms": JAW_TERMS} if region.jaw else {}),
            "training identities": training,
            "expressions": region.expressions,
            "and per identity 60 random mixes of one to four expressions": "seeds 0-11",
            "samples": fitted["samples"],
            "points": fitted["points"],
            "handles": fitted["handles"],
        }
        path = ROOT / "stages" / "core" / name
        write_model(path, model)  # scores() reads it back through SkinModel
        model["held-out error over motion, on the reference's skin"] = scores(kit, name, region, held_out)
        write_model(path, model)
        print(
            f"{path}: {len(chosen[REGION_SIDES[region.region][-1]][0])} points, {path.stat().st_size} bytes"
        )


if __name__ == "__main__":
    main()
