"""Whole characters: parts found and given roles, and each part moved by its role (core/parts.py,
core/part_motion.py). On ICT FaceKit's whole head: the reference is T + (S' - S) per part."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from stages.core.landmarks import Landmarks
from stages.core.mesh_io import Mesh
from stages.core.parts import (
    FaceAxes,
    Part,
    PartsError,
    detect_roles,
    find_parts,
    obj_face_names,
    read_parts,
    write_parts,
)
from stages.core.similarity import off_rigid
from tests.conftest import ICT_DIR as ICT
from tests.meshes import quad_grid, random_rigid, uv_sphere

# -- parts of a mesh -------------------------------------------------------------------------------


def split_along_seam(mesh: Mesh, column: float) -> Mesh:
    """The mesh with every vertex at x == column duplicated for the faces right of it (a UV seam)."""
    vertices = list(mesh.vertices)
    on_seam = np.flatnonzero(np.isclose(mesh.vertices[:, 0], column))
    copy = {v: len(vertices) + k for k, v in enumerate(on_seam)}
    vertices += [mesh.vertices[v] for v in on_seam]
    indices = mesh.face_vertex_indices.copy()
    faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    centres = np.array([mesh.vertices[indices[faces == f]].mean(0)[0] for f in range(mesh.n_faces)])
    for corner, (vertex, face) in enumerate(zip(indices, faces, strict=True)):
        if vertex in copy and centres[face] > column:
            indices[corner] = copy[vertex]
    return Mesh(np.array(vertices), mesh.face_vertex_counts, indices)


def test_a_uv_seam_is_welded_into_one_part_and_a_named_part_that_touches_stays_apart():
    skin = split_along_seam(quad_grid(6, 6), column=float(np.median(quad_grid(6, 6).vertices[:, 0])))
    lash = quad_grid(2, 2)
    lash = lash.with_vertices(lash.vertices * 0.2 + skin.vertices[0] - lash.vertices[0] * 0.2)  # touches
    mesh = Mesh(
        np.concatenate([skin.vertices, lash.vertices]),
        np.concatenate([skin.face_vertex_counts, lash.face_vertex_counts]),
        np.concatenate([skin.face_vertex_indices, lash.face_vertex_indices + skin.n_vertices]),
    )
    names = ["skin"] * skin.n_faces + ["lash"] * lash.n_faces
    parts = find_parts(mesh, names)
    assert [(p.name, len(p.vertices)) for p in parts] == [
        ("skin", skin.n_vertices),
        ("lash", lash.n_vertices),
    ]
    # without names every coincident vertex joins: one part
    assert len(find_parts(mesh, None)) == 1


def test_a_parts_file_round_trips_and_a_bad_one_names_the_problem(tmp_path):
    parts = [Part("face", "skin", np.arange(0, 10)), Part("teeth", "upper_teeth", np.arange(10, 14))]
    write_parts(parts, tmp_path / "parts.json")
    back = read_parts(tmp_path / "parts.json", 14)
    assert [(p.name, p.role, p.vertices.tolist()) for p in back] == [
        ("face", "skin", list(range(10))), ("teeth", "upper_teeth", [10, 11, 12, 13])
    ]  # fmt: skip
    assert json.loads((tmp_path / "parts.json").read_text())["parts"][1]["vertices"] == [[10, 13]]

    def part(role, first, last):
        return {"name": role, "role": role, "vertices": [[first, last]]}

    cases = {
        "role 'hat'; roles are skin": [part("hat", 0, 13)],
        "vertex 5 is in more than one part": [part("skin", 0, 9), part("attached", 5, 6)],
        "beyond the mesh's 14": [part("skin", 0, 20)],
        "exactly one part must have the role 'skin'": [part("attached", 0, 13)],
        "not a parts file": [{"name": "a"}],
    }
    for message, document in cases.items():
        (tmp_path / "bad.json").write_text(json.dumps({"parts": document}))
        with pytest.raises(PartsError, match=message):
            read_parts(tmp_path / "bad.json", 14)


# -- ICT FaceKit's whole head ----------------------------------------------------------------------

EXPRESSIONS = {
    "rest": {},  # the source's neutral itself
    "jaw_open": {"jawOpen": 1.0},
    "blink": {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0},
    "smile_brows": {"mouthSmile_L": 1.0, "mouthSmile_R": 1.0, "browInnerUp_L": 1.0, "browInnerUp_R": 1.0},
}
NECK_AND_FACE = np.arange(11248)  # ICT's face region, head and neck: what a skin-only capture holds
STILL = {  # parts the reference keeps still in a frame
    "rest": ("upper_teeth", "lower_teeth", "eyeball"),
    "jaw_open": ("upper_teeth", "eyeball"),
    "blink": ("upper_teeth", "lower_teeth", "eyeball"),
    "smile_brows": ("upper_teeth", "lower_teeth", "eyeball"),
}


@pytest.fixture(scope="module", params=["skin-only source", "whole-head source"])
def whole_head(request):
    """An ICT identity's whole head (17 pieces) driven by another's face region or whole head."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.chain import correspond
    from stages.datasets.ict_capture import ACTOR, TARGETS
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    marks = kit.info["idx_to_landmark_verts"]
    target = kit.neutral.with_vertices(kit.vertices(identity=TARGETS["ict_b"]))
    whole_source = request.param == "whole-head source"
    source = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    if not whole_source:
        source = kit.face_region(source.vertices)
    source_landmarks, target_landmarks = Landmarks(source.vertices[marks]), Landmarks(target.vertices[marks])
    chain = correspond(source, source_landmarks, target, target_landmarks)
    frames = np.stack(
        [kit.vertices(identity=ACTOR, expression=w)[: source.n_vertices] for w in EXPRESSIONS.values()]
    )
    roles = detect_roles(target, find_parts(target, names), target_landmarks)
    source_parts = []  # a skin-only source has no parts to follow
    if whole_source:
        source_parts = detect_roles(source, find_parts(source, names), source_landmarks).parts
    motion = chain.character_motion(
        target, roles.parts, target_landmarks, source, source_parts, source_landmarks, names
    )
    skin = chain.retargeter(target, frames=len(frames), face_names=names, motion=motion).frames(list(frames))
    posed = motion.pose(np.asarray(skin), frames)
    result = np.stack([chain.to_target_frame(p) for p in posed])
    reference = np.stack(
        [kit.vertices(identity=TARGETS["ict_b"], expression=w) for w in EXPRESSIONS.values()]
    )
    return request.param, target, roles.parts, result, reference


def by_role(parts, role):
    return [p for p in parts if p.role == role]


def test_skin_the_source_keeps_still_stays_still_on_a_jaw_open(whole_head):
    """VTC's least squares spread the jaw's motion down the neck: of the 4,686 skin vertices ICT's jaw
    open keeps still (below 0.01 cm), 807 moved more than 0.05 cm with a source with parts, 813 from the
    face region alone. Where the source keeps still the result keeps still (retarget.hold_still): 102
    and 474 with the hold fading out by 0.04 cm of source motion, up to 0.21 cm at the neck's base,
    where the source's points move 0.02-0.05 cm; 2 and 56 with it fading out by 0.17 cm, the worst
    0.053 cm with parts. A skin-only source's worst was the back wall of its mouth socket (0.17 cm):
    held to the skull behind the throat depth (HiddenSkin), 20 vertices, the worst 0.06 cm."""
    source, target, parts, result, reference = whole_head
    k = list(EXPRESSIONS).index("jaw_open")
    skin = np.concatenate([p.vertices for p in by_role(parts, "skin")])
    still = skin[np.linalg.norm(reference[k, skin] - target.vertices[skin], axis=1) < 0.01]
    moved = np.linalg.norm(result[k, still] - target.vertices[still], axis=1)
    share = (moved > 0.05).mean()
    assert len(still) > 4000 and share <= (0.002 if source == "whole-head source" else 0.01), share
    assert moved.max() <= 0.07, moved.max()


def test_the_sources_neutral_gives_the_targets_neutral_every_part_exactly(whole_head):
    """Lashes and eye meshes touch the lids, so that a move far below any error figure still makes
    triangles cross: joined onto their leaders' point (Coincident), 115 of head_g's lash and eye-mesh
    vertices left the rest frame by up to 2.6e-5 cm and 99 more triangles crossed than in the
    neutral (bench_whole_head's heads: 41-106)."""
    from stages.core.parts import weld_map
    from stages.evaluation.metrics import self_intersecting

    _, target, _, result, _ = whole_head
    rest = result[list(EXPRESSIONS).index("rest")]
    assert np.abs(rest - target.vertices).max() <= 1e-9
    triangles, welded = target.triangles(), weld_map(target)
    crossing = [len(self_intersecting(v, triangles, welded)) for v in (rest, target.vertices)]
    assert abs(crossing[0] - crossing[1]) <= 2, crossing  # 1e-15 cm of round-off may flip a touching one


def test_the_whole_heads_parts_get_their_roles(whole_head):
    _, _, parts, _, _ = whole_head
    counts = {role: len(by_role(parts, role)) for role in ("skin", "eyeball", "upper_teeth", "lower_teeth",
                                                            "gums", "attached")}  # fmt: skip
    # the face with head, mouth and eye sockets; sclera and iris per eye; 32 teeth; gums with tongue;
    # lacrimal fluid, eye blend, eye occlusion and lashes per eye
    assert counts == {"skin": 1, "eyeball": 4, "upper_teeth": 16, "lower_teeth": 16, "gums": 1, "attached": 8}


def test_rigid_parts_stay_rigid_and_still_parts_stay(whole_head):
    _, target, parts, result, reference = whole_head
    for k, frame in enumerate(EXPRESSIONS):
        for part in by_role(parts, "eyeball") + by_role(parts, "upper_teeth") + by_role(parts, "lower_teeth"):
            moved = result[k][part.vertices]
            assert off_rigid(target.vertices[part.vertices], moved) <= 0.005, (frame, part.name)
        for role in STILL[frame]:
            vertices = np.concatenate([p.vertices for p in by_role(parts, role)])
            still = np.linalg.norm(reference[k][vertices] - target.vertices[vertices], axis=1).max()
            assert still < 1e-3  # the model files round to 1e-5 cm
            error = np.linalg.norm(result[k][vertices] - reference[k][vertices], axis=1).mean()
            # a skin-only source's chin reads the smile as a jaw closing past the bite: held at the bite
            assert error <= 0.02, (frame, role, error)


def test_parts_touching_in_the_neutral_touch_in_every_frame(whole_head):
    _, target, _, result, _ = whole_head
    size = np.linalg.norm(np.ptp(target.vertices, axis=0))
    pairs = cKDTree(target.vertices).query_pairs(1e-7 * size, output_type="ndarray")
    assert len(pairs) > 700  # lashes, lacrimal fluid and eye occlusion on the lids
    gaps = np.linalg.norm(result[:, pairs[:, 0]] - result[:, pairs[:, 1]], axis=2)
    assert gaps.max() <= 1e-3


def test_lower_teeth_follow_the_jaw(whole_head):
    source, _, parts, result, reference = whole_head
    lower = np.concatenate([p.vertices for p in by_role(parts, "lower_teeth")])
    k = list(EXPRESSIONS).index("jaw_open")
    motion = np.linalg.norm(reference[k][lower] - whole_head[1].vertices[lower], axis=1).mean()
    error = np.linalg.norm(result[k][lower] - reference[k][lower], axis=1).mean()
    # measured: 0.09 cm with the source's own teeth; from a skin-only source's skin by the jaw model
    # (core.part_motion.JawFromSkin) 0.13 cm, where the chin's own rigid motion left 0.39; on 3.08 cm
    assert motion > 3.0 and error <= (0.1 if source == "whole-head source" else 0.2), error


def test_the_lids_close_on_a_blink(whole_head):
    """A skin-only source's lids end at their margins. The target's upper-lid margins, whose closest points
    on the resampled target faced away, bound to the nearest vertex facing their way, on the lower lid 0.17
    to 0.42 cm off, and stayed open on a blink: 0.54 cm off. They have no partner there
    (retarget.unpartnered) and move as the skin the cylinder cannot see: 0.31 cm."""
    from stages.datasets.ict_facekit import FACE_REGION_VERTICES

    _, target, _, result, reference = whole_head
    k = list(EXPRESSIONS).index("blink")
    face = np.arange(FACE_REGION_VERTICES)
    lids = face[np.abs(target.vertices[face, 1] - 3.8) < 0.5]  # the band of both eyes
    motion = np.linalg.norm(reference[k][lids] - target.vertices[lids], axis=1)
    error = np.linalg.norm(result[k][lids] - reference[k][lids], axis=1)
    # measured: 0.31 cm from a skin-only source (0.54 before), 0.23 from a source with parts
    assert motion.max() > 0.8 and error.max() <= 0.35, error.max()


def test_the_skin_the_cylinder_cannot_see_follows_the_source(whole_head):
    """The mouth bag and the eye sockets have no partner through the cylinder: they follow the source's own
    hidden skin where it has one, else the skull and the jaw (VTC's guess was 123 % and 263 % off)."""
    from stages.datasets.ict_facekit import EYE_SOCKET_VERTICES, MOUTH_SOCKET_VERTICES

    source, target, _, result, reference = whole_head
    # measured (bench_whole_head): whole-head source 4.5 %, 34 % and 7.2 %, skin-only source 36 %, 112 % and
    # 57 %; the skin-only source's eye sockets guided by the lid model (core.part_motion.SkinModel): 24.8 %,
    # the goal of issue #30 30 %; its mouth socket on the jaw open by the open-mouth model, which reads the
    # jaw too (core.part_motion.jaw_terms), 10.2 % (the goal 15 %; by the bones' rule 35 %), and on the smile
    # by the mouth model 11.6 % (10.2 % not yielding to the inner lips: the smile's socket folded)
    bounds = {"whole-head source": (0.1, 0.5, 0.1), "skin-only source": (0.15, 0.3, 0.15)}[source]
    frames = (("jaw_open", MOUTH_SOCKET_VERTICES), ("blink", EYE_SOCKET_VERTICES),
              ("smile_brows", MOUTH_SOCKET_VERTICES))  # fmt: skip
    for (frame, vertices), bound in zip(frames, bounds, strict=True):
        k = list(EXPRESSIONS).index(frame)
        motion = np.linalg.norm(reference[k][vertices] - target.vertices[vertices], axis=1).mean()
        error = np.linalg.norm(result[k][vertices] - reference[k][vertices], axis=1).mean()
        assert motion > 0.1 and error <= bound * motion, (frame, error, motion)


def test_each_lip_follows_its_own_lip_on_a_jaw_open(whole_head):
    """The target's lips touch in the neutral, so the closest point of 101 upper-lip vertices lay on the
    lower lip and they went down with the jaw: 3.13 cm off on a jaw open (the same transfer with a perfect
    correspondence: 0.98). Bound to their own lip (core.parts.lip_sides), measured: 0.72 cm."""
    from stages.datasets.ict_facekit import FACE_REGION_VERTICES

    _, target, _, result, reference = whole_head
    k = list(EXPRESSIONS).index("jaw_open")
    face = np.arange(FACE_REGION_VERTICES)
    assert np.linalg.norm(result[k][face] - reference[k][face], axis=1).max() <= 1.0


def test_the_inner_lips_follow_their_own_lip_on_a_jaw_open(whole_head):
    """The inner lips touch in the neutral, and the cylinder cannot see them: they follow the source's
    own inner lips (HiddenSkin), whose closest point to the lower lip's inner side lay on the upper lip.
    That side stayed up while the lip went down with the jaw, in a comb of folds over the lower teeth,
    0.70 cm off with either source. Each follows its own lip (core.parts.on_other_lip), measured: 0.50
    cm from a skin-only source, 0.42 from a source with parts (its inner lips 0.26)."""
    from stages.core.parts import lip_sides
    from stages.datasets.ict_facekit import ICTFaceKit

    _, target, _, result, reference = whole_head
    marks = ICTFaceKit(ICT).info["idx_to_landmark_verts"]
    lips = np.flatnonzero(lip_sides(target, Landmarks(target.vertices[marks])) != 0)
    k = list(EXPRESSIONS).index("jaw_open")
    assert len(lips) > 2000
    assert np.linalg.norm(result[k][lips] - reference[k][lips], axis=1).max() <= 0.55


def test_lashes_sweep_with_the_sources_lashes_on_a_blink(whole_head):
    source, target, parts, result, reference = whole_head
    lashes = np.concatenate([p.vertices for p in parts if p.name.startswith("M_EyeLashes")])
    k = list(EXPRESSIONS).index("blink")
    motion = np.linalg.norm(reference[k][lashes] - target.vertices[lashes], axis=1).mean()
    error = np.linalg.norm(result[k][lashes] - reference[k][lashes], axis=1).mean()
    # measured: 7.6 % of their motion following the source's own lashes; from a skin-only source 43 %
    # wrapped to the lid, 13.9 % by the lid model (core.part_motion.SkinModel) ramped in from the roots
    # (LID_RAMP; the goal of issue #30 15 %)
    assert motion > 0.5 and error <= (0.1 if source == "whole-head source" else 0.15) * motion, error / motion


def test_the_eye_meshes_ict_keeps_still_on_a_blink_stay_still_and_the_rest_close_in(whole_head):
    """ICT's eye blend meshes do not move on a blink; wrapped to a skin-only source's lids they moved
    0.75 cm, by the lid model 0.006. Its eye occlusion and lacrimal fluid move with the lids: from a
    skin-only source 47 % and 28 % of their motion off wrapped, 30 % and 25 % by the lid model."""
    source, target, parts, result, reference = whole_head
    k = list(EXPRESSIONS).index("blink")
    for prefix, share in (("M_EyeBlend", None), ("M_EyeOcclusion", 0.35), ("M_LacrimalFluid", 0.3)):
        vertices = np.concatenate([p.vertices for p in parts if p.name.startswith(prefix)])
        motion = np.linalg.norm(reference[k][vertices] - target.vertices[vertices], axis=1)
        error = np.linalg.norm(result[k][vertices] - reference[k][vertices], axis=1)
        if share is None:
            assert motion.max() < 1e-3 and error.max() <= 0.02, (prefix, error.max())
        else:
            assert error.mean() <= share * motion.mean(), (prefix, error.mean() / motion.mean())


def test_the_lid_model_poses_icts_own_lids_parts_on_a_held_out_face_from_its_skin():
    """The lid model (stages/core/lid_model.json, workflow/scripts/fit_region_models.py) on a face it was not
    fitted on, read off the reference's own skin: what it can do where the skin is right. Measured on
    ict_b's blink: lashes and eye occlusion 2.7 %, eye sockets 10.8 % of their motion off (on the same
    skin the wrap left the lashes 36 % off, and the sockets' nearest visible skin 122 %); 666 of the 768
    socket vertices lie within its reach (LID_SKIN_REACH)."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.core.part_motion import LID_SKIN_REACH, SkinModel, skin_of
    from stages.datasets.ict_capture import TARGETS
    from stages.datasets.ict_facekit import EYE_SOCKET_VERTICES, FACE_REGION_VERTICES, ICTFaceKit

    kit = ICTFaceKit(ICT)
    neutral = kit.neutral.with_vertices(kit.vertices(identity=TARGETS["ict_b"]))
    blink = kit.vertices(identity=TARGETS["ict_b"], expression=EXPRESSIONS["blink"])
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    parts = [p.vertices for p in find_parts(neutral, names) if p.name.startswith(("M_EyeLashes", "M_EyeOcc"))]
    face = np.flatnonzero(neutral.face_vertex_indices[neutral.face_starts] < FACE_REGION_VERTICES)
    landmarks = Landmarks(neutral.vertices[kit.info["idx_to_landmark_verts"]])
    skin = skin_of(neutral, face)
    lids = SkinModel("lid_model.json", neutral.vertices, neutral, landmarks, skin, parts, EYE_SOCKET_VERTICES,
                     LID_SKIN_REACH)  # fmt: skip
    posed = lids.pose(blink[None], np.eye(4)[None])[0]
    for vertices, share, reached in ((np.concatenate(parts), 0.05, 1.0), (EYE_SOCKET_VERTICES, 0.15, 0.8)):
        columns = np.flatnonzero(np.isin(lids.vertices, vertices))
        assert len(columns) >= reached * len(vertices), len(columns)
        truth = blink[lids.vertices[columns]]
        error = np.linalg.norm(posed[columns] - truth, axis=1).mean()
        motion = np.linalg.norm(truth - neutral.vertices[lids.vertices[columns]], axis=1).mean()
        assert error <= share * motion, (error / motion, share)


SAME_CROSSINGS = 10  # triangles of some 7,700: as many as the reference's (the spikes' goal, issue #30)


def test_the_whole_head_crosses_itself_no_more_than_the_reference_on_a_blink_and_a_smile(whole_head):
    """Self-intersecting triangles of the whole head (pymeshlab; vertices that coincide in the neutral
    taken as one corner, metrics.self_intersecting), against the reference's 7522 and 7156, give or take
    SAME_CROSSINGS: a skin-only source 7337 and 7108, a source with parts 7431 and 6913 (7391, 7155, 7469
    and 6975 while coincident vertices left the neutral's touching places, Coincident).

    Counted without that weld, so that touching parts crossed where their vertices coincide exactly (the
    reference's 7786 and 7696): a skin-only source 7702 and 7596, its lashes wrapped to the
    lids and turning as the skin around their roots turns (one triangle's frame per lash gave 8072 and
    7780); a source with parts 7788 and 7520, each lash card following its own card and the lid margins
    next to the source's lashes moved as hidden skin (the lids bound to the source's lashes folded: 8096
    and 7776). Its blink went from 7784 to 7788 when the gums, fitted onto the source's, began to move
    by the 0.038 cm the source's and the reference's gums move on a blink: 4 skin triangles more,
    1787 as many as the reference's. A skin-only source's lashes and eye meshes by the lid model: 7971 on
    the blink, through the lids; ramped in from their roots over a lash's length (LID_RAMP), 7743."""
    from stages.core.parts import weld_map
    from stages.evaluation.metrics import self_intersecting

    _, target, _, result, reference = whole_head
    triangles, welded = target.triangles(), weld_map(target)
    for frame in ("blink", "smile_brows"):
        k = list(EXPRESSIONS).index(frame)
        ours, theirs = (len(self_intersecting(v[k], triangles, welded)) for v in (result, reference))
        assert ours <= theirs + SAME_CROSSINGS, (frame, ours, theirs)


def test_the_skin_stays_out_of_the_eyeballs_and_teeth(whole_head):
    """The collision pass (core/contacts.py) puts back what VTC moved into a rigid part: the reference
    itself has 32-301 such vertices per frame, the transfer without the pass had 58-319."""
    from stages.evaluation.metrics import entering_rigid_parts

    _, target, parts, result, reference = whole_head
    for k, frame in enumerate(EXPRESSIONS):
        if frame != "rest":
            assert entering_rigid_parts(target, parts, reference[k]) >= 30, frame  # lips pressed onto teeth
        assert entering_rigid_parts(target, parts, result[k]) <= 10, frame  # measured: 0-4 per frame


@pytest.fixture(scope="module", params=[False, True], ids=["skin-only source", "whole-head source"])
def jaw_open_held_out(request):
    """A jaw open onto a whole head of an identity no bench or test targets, from a skin-only source (face,
    head and neck, as a 4D capture gives) or one with every part: (target, its landmarks, result,
    reference)."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.chain import correspond
    from stages.core.parts import sub_mesh
    from stages.datasets.ict_capture import ACTOR
    from stages.datasets.ict_facekit import ICTFaceKit

    whole_source = request.param
    kit = ICTFaceKit(ICT)
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    marks = kit.info["idx_to_landmark_verts"]
    identity = {"identity007": 1.2, "identity002": -1.1, "identity009": -0.6}
    target = kit.neutral.with_vertices(kit.vertices(identity=identity))
    head = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    source = head if whole_source else sub_mesh(head, NECK_AND_FACE)[0]
    source_landmarks, target_landmarks = Landmarks(source.vertices[marks]), Landmarks(target.vertices[marks])
    chain = correspond(source, source_landmarks, target, target_landmarks)
    parts = detect_roles(target, find_parts(target, names), target_landmarks).parts
    own = detect_roles(source, find_parts(source, names), source_landmarks).parts if whole_source else []
    motion = chain.character_motion(target, parts, target_landmarks, source, own, source_landmarks, names)
    frame = kit.vertices(identity=ACTOR, expression={"jawOpen": 1.0})[: source.n_vertices]
    skin = chain.retargeter(target, frames=1, face_names=names, motion=motion).frames([frame])
    result = chain.to_target_frame(motion.pose(np.asarray(skin), frame[None])[0])
    reference = kit.vertices(identity=identity, expression={"jawOpen": 1.0})
    return target, target_landmarks, result, reference


@pytest.fixture(scope="module")
def head_g_from_the_actor():
    """bench_whole_head's head_g driven by the actor with every part through a jaw open and a blink:
    (target, its landmarks, results, references)."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.chain import correspond
    from stages.datasets.ict_capture import ACTOR
    from stages.datasets.ict_facekit import ICTFaceKit
    from stages.datasets.ict_whole_heads import TARGETS

    kit = ICTFaceKit(ICT)
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    marks = kit.info["idx_to_landmark_verts"]
    identity = TARGETS["head_g"][0]
    target = kit.neutral.with_vertices(kit.vertices(identity=identity))
    source = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    source_landmarks, target_landmarks = Landmarks(source.vertices[marks]), Landmarks(target.vertices[marks])
    chain = correspond(source, source_landmarks, target, target_landmarks)
    parts = detect_roles(target, find_parts(target, names), target_landmarks).parts
    own = detect_roles(source, find_parts(source, names), source_landmarks).parts
    motion = chain.character_motion(target, parts, target_landmarks, source, own, source_landmarks, names)
    expressions = [{"jawOpen": 1.0}, {"eyeBlink_L": 1.0, "eyeBlink_R": 1.0}]
    frames = np.stack([kit.vertices(identity=ACTOR, expression=w) for w in expressions])
    skin = chain.retargeter(target, frames=len(frames), face_names=names, motion=motion).frames(list(frames))
    results = np.stack([chain.to_target_frame(p) for p in motion.pose(np.asarray(skin), frames)])
    references = np.stack([kit.vertices(identity=identity, expression=w) for w in expressions])
    return target, target_landmarks, results, references


def test_a_mouths_corner_goes_down_by_its_lips_on_a_jaw_open(head_g_from_the_actor):
    """A mouth's corner, where neither lip is nearer along the skin (core.parts.lip_sides), bound to the
    lower lip and went down with the jaw: on bench_whole_head's head_g the corner vertex moved 2.55 cm on
    a jaw open where the reference moves it 1.64, the face region's worst vertex. It binds off the faces
    of one lip alone now (core.parts.corner_off_one_lip). Here, in-process, the worst vertex within 0.5 cm
    of a corner: 0.94 cm off before, 0.39 now."""
    target, landmarks, results, references = head_g_from_the_actor
    corners = landmarks.points[[48, 54]]
    near = np.flatnonzero(np.linalg.norm(target.vertices[:9409, None] - corners, axis=2).min(1) < 0.5)
    error = np.linalg.norm(results[0][near] - references[0][near], axis=1)
    assert error.max() <= 0.5  # 0.94 before, 0.39 after


def test_an_eye_socket_the_actor_keeps_still_stays_still_on_a_blink(head_g_from_the_actor):
    """head_g's eye socket row behind the eyeball's equator lies 0.34 cm higher than the source's, and
    ICT's blink moves the source's socket with a step across one edge: taking its closest point on the
    source's hidden skin, the row moved 0.25 cm on a blink where the reference keeps it still. Its partner
    is now placed by the target's skin bent onto the source's, held at the visible skin's correspondence
    (core.part_motion.hidden_partner_points): 0.21 cm."""
    from stages.datasets.ict_facekit import EYE_SOCKET_VERTICES

    target, _, results, references = head_g_from_the_actor
    sockets = np.asarray(EYE_SOCKET_VERTICES)
    still = sockets[np.linalg.norm(references[1][sockets] - target.vertices[sockets], axis=1) < 0.01]
    assert len(still) > 50
    moved = np.linalg.norm(results[1][still] - target.vertices[still], axis=1)
    assert moved.max() <= 0.225, moved.max()  # 0.25 before, 0.21 now


def test_the_neck_the_actor_keeps_still_stays_still_on_a_jaw_open(jaw_open_held_out):
    """Skin the cylinder cannot see at the base of the neck (behind the collar's curve) took the jaw's
    rigid motion, 14 cm below its hinge: on this identity 5.0 cm (a skin-only source) and 7.6 cm (a
    source with parts) on a jaw open, where the reference keeps it still. Bones now guide only the hidden
    skin near them; measured after: 0.089 cm with either source (0.016 since the jaw line binds past the
    resampled target's curtains)."""
    target, _, result, reference = jaw_open_held_out
    neck = np.arange(9409, NECK_AND_FACE[-1] + 1)  # ICT's head and neck, behind the face region
    still = neck[np.linalg.norm(reference[neck] - target.vertices[neck], axis=1) < 0.01]
    assert len(still) > 1000
    assert np.linalg.norm(result[still] - target.vertices[still], axis=1).max() <= 0.15


def test_the_jaw_line_goes_down_with_the_chin_on_a_jaw_open(jaw_open_held_out):
    """Where the chin overhangs the neck, the mesh image sees the chin and the resampled target hangs a
    curtain from it to the neck (retarget.curtain_triangles); the jaw line bound to it stayed with the
    neck as the chin went down, a fold under the chin. On this identity the skin below the mouth's
    corners erred up to 0.69 cm on a jaw open with either source; bound past the curtain, 0.41."""
    from stages.evaluation.pictures import camera_axes

    target, landmarks, result, reference = jaw_open_held_out
    points = landmarks.points
    _, up = camera_axes(points)
    corners = min(points[48] @ up, points[54] @ up)  # the mouth's corners' height
    below_the_mouth = NECK_AND_FACE[target.vertices[NECK_AND_FACE] @ up < corners]
    assert len(below_the_mouth) > 2000
    assert np.linalg.norm(result[below_the_mouth] - reference[below_the_mouth], axis=1).max() <= 0.5


def test_a_vertex_pushed_into_a_moving_rigid_part_goes_back_onto_its_surface():
    """core/contacts.py on a closed sphere moving rigidly: a patch pressed into it ends on its surface,
    a vertex inside it in the neutral (the model's design) and a patch out of reach stay as posed."""
    from stages.core.contacts import RigidObstacle
    from stages.core.landmarks import ray_casting_scene
    from stages.core.open3d_lite import o3d

    sphere = uv_sphere(24, 15, radius=5.0)
    x, y = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5))
    patch = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, 5.3)])  # 0.3 above the north pole
    far = patch + [0.0, 0.0, 3.0]  # beyond CONTACT_REACH (1 at an eye distance of 10)
    aligned = np.vstack([sphere.vertices, patch, [[0.0, 0.0, 4.0]], far])
    first = sphere.n_vertices
    movers = np.arange(first, len(aligned))
    obstacle = RigidObstacle(sphere, aligned, movers, eye_distance=10.0)
    assert list(obstacle.movers) == list(range(first, first + 25))  # neither the inside one nor the far
    motion = random_rigid(3)[None]
    pressed = aligned.copy()
    pressed[first:, 2] -= 1.0  # the patch 0.7 into the sphere, the far patch still outside
    out = (pressed @ motion[0, :3, :3].T + motion[0, :3, 3])[None]
    before = out.copy()
    assert len(obstacle.push_out(out, motion)) == 25
    at_rest = (out[0] - motion[0, :3, 3]) @ motion[0, :3, :3]
    scene = ray_casting_scene(sphere)
    distance = scene.compute_signed_distance(o3d.core.Tensor(at_rest[first : first + 25].astype(np.float32)))
    # CLEARANCE at this eye distance, along the interpolated normal (not the facet's): within 1 %
    assert np.allclose(distance.numpy(), 0.05, atol=5e-4)
    assert np.array_equal(out[0, first + 25 :], before[0, first + 25 :])
    assert np.array_equal(out[0, :first], before[0, :first])


def test_a_push_that_turns_a_thin_face_over_carries_its_other_corners_along():
    """A lid's margin is a strip of tiny triangles between the lid and the eyeball: pushing the corners
    on the eyeball's side out along the eyeball's normal turned them over (ICT's head_c on a look to the
    left: 17 flipped faces, the reference none). The corners not pushed then take the pushed ones' mean
    push, ring by ring, so the face keeps its side; faces the pass did not turn are left alone."""
    from stages.core.part_motion import carry_pushes_over_turned_faces, faces_around

    # two thin triangles facing +z: a strip 0.02 wide; vertex 3 lies apart, on an untouched triangle
    rest = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.02, 0.0], [1.0, 0.02, 0.0],
                     [5.0, 0.0, 0.0], [6.0, 0.0, 0.0], [5.0, 1.0, 0.0]])  # fmt: skip
    triangles = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    corners = rest[triangles]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    before = rest[None].copy()
    out = before.copy()
    out[0, 0] += [0.0, 0.05, 0.0]  # pushed across the strip: the first triangle turns over
    out[0, 4] += [0.0, 0.0, 0.5]  # pushed off its plane without turning its triangle
    pushed = np.zeros((1, len(rest)), dtype=bool)
    pushed[0, [0, 4]] = True
    faces_of = faces_around(triangles, len(rest))
    carry_pushes_over_turned_faces(out, before, pushed, triangles, normals, faces_of)
    now = out[0][triangles]
    sides = np.einsum("fd,fd->f", np.cross(now[:, 1] - now[:, 0], now[:, 2] - now[:, 0]), normals)
    assert (sides > 0).all()
    assert np.allclose(out[0, [1, 2]], rest[[1, 2]] + [0.0, 0.05, 0.0])  # carried by vertex 0's push
    assert np.array_equal(out[0, [5, 6]], rest[[5, 6]])  # its face did not turn: nothing carried
    assert np.allclose(out[0, 4], rest[4] + [0.0, 0.0, 0.5])


def test_a_jaw_does_not_close_past_the_bite():
    """A closing turn is taken out (the teeth meet in the neutral), an opening beyond JAW_RAMP is kept,
    and one within it is scaled with its angle, so that frames do not jump."""
    from scipy.spatial.transform import Rotation

    from stages.core.part_motion import JAW_RAMP, without_closing

    right = np.array([1.0, 0.0, 0.0])
    jaw = np.repeat(np.eye(4)[None], 4, axis=0)
    angles = [-5.0, 0.0, JAW_RAMP / 2, 10.0]
    jaw[:, :3, :3] = Rotation.from_rotvec(np.radians(angles)[:, None] * right).as_matrix()
    jaw[:, :3, 3] = [0.0, -0.2, 0.1]
    skull = np.repeat(random_rigid(5)[None], 4, axis=0)
    held = np.linalg.inv(skull) @ without_closing(skull, skull @ jaw, right)
    assert np.allclose(held[0], np.eye(4)) and np.allclose(held[1], np.eye(4))
    assert np.allclose(held[3], jaw[3])
    turn = np.degrees(Rotation.from_matrix(held[2, :3, :3]).as_rotvec() @ right)
    assert np.isclose(turn, JAW_RAMP / 4) and np.allclose(held[2, :3, 3], jaw[2, :3, 3] / 2)


def split_uv_seams(mesh: Mesh, face_names: list[str]) -> Mesh:
    """The mesh as game, glTF and FBX exports write it: a vertex per distinct (position, UV), the
    duplicates after the originals; seams inside one named piece (along a border between two names
    an exporter leaves the vertices apart, and so does the weld)."""
    faces = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    names_of = {}
    for vertex, face in zip(mesh.face_vertex_indices, faces, strict=True):
        names_of.setdefault(int(vertex), set()).add(face_names[face])
    vertices, indices, first_uv, copies = list(mesh.vertices), mesh.face_vertex_indices.copy(), {}, {}
    for corner, (vertex, uv) in enumerate(zip(mesh.face_vertex_indices, mesh.corner_uvs, strict=True)):
        key = (int(vertex), tuple(np.round(uv, 9)))
        first_uv.setdefault(int(vertex), key)
        if first_uv[int(vertex)] != key and len(names_of[int(vertex)]) == 1:
            if key not in copies:
                copies[key] = len(vertices)
                vertices.append(mesh.vertices[vertex])
            indices[corner] = copies[key]
    return Mesh(np.array(vertices), mesh.face_vertex_counts, indices, mesh.corner_uvs)


def test_a_head_split_at_its_uv_seams_gives_the_welded_heads_result():
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.chain import correspond
    from stages.datasets.ict_capture import ACTOR, TARGETS
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    names = obj_face_names(kit.model_dir / "generic_neutral_mesh.obj")
    marks = kit.info["idx_to_landmark_verts"]
    welded_head = kit.neutral.with_vertices(kit.vertices(identity=TARGETS["ict_b"]))
    split = split_uv_seams(welded_head, names)
    assert split.n_vertices > welded_head.n_vertices + 100  # the head's seams
    source = kit.face_region(kit.vertices(identity=ACTOR))
    expression = {"jawOpen": 0.6, "mouthSmile_L": 0.5}
    frame = kit.vertices(identity=ACTOR, expression=expression)[: source.n_vertices]
    source_landmarks = Landmarks(source.vertices[marks])
    results = []
    for target in (welded_head, split):
        chain = correspond(source, source_landmarks, target, Landmarks(target.vertices[marks]))
        results.append(chain.to_target_frame(chain.retargeter(target, face_names=names).frame(frame)))
    duplicates = np.arange(welded_head.n_vertices, split.n_vertices)
    assert np.abs(results[1][: welded_head.n_vertices] - results[0]).max() <= 1e-6
    originals = cKDTree(welded_head.vertices).query(split.vertices[duplicates])[1]
    assert np.abs(results[1][duplicates] - results[0][originals]).max() <= 1e-6  # the seams stay closed


def face_with(face: Mesh, piece: Mesh, at: np.ndarray) -> tuple[Mesh, np.ndarray, np.ndarray]:
    """A face and another piece moved to ``at``, as one mesh; the face's vertices and the piece's."""
    mesh = Mesh(
        np.concatenate([face.vertices, piece.vertices + at]),
        np.concatenate([face.face_vertex_counts, piece.face_vertex_counts]),
        np.concatenate([face.face_vertex_indices, piece.face_vertex_indices + face.n_vertices]),
    )
    return mesh, np.arange(face.n_vertices), np.arange(face.n_vertices, mesh.n_vertices)


def test_the_targets_eyeballs_turn_as_the_sources_turn():
    """Gaze: a source eyeball turned within a still skull turns the target's eyeball the same way,
    about its own centre (ICT FaceKit's expressions never turn its eyeballs, so synthetic faces)."""
    from scipy.spatial.transform import Rotation

    from stages.core.part_motion import PartMotion
    from stages.datasets.demo import actor
    from tests.meshes import uv_sphere

    face = actor()
    landmarks = face.landmarks()
    centre = landmarks.points[42:48].mean(0) - [0.0, 0.0, 1.2]
    mesh, skin, ball = face_with(face.mesh, uv_sphere(16, 9, radius=0.7), centre)
    parts = [Part("face", "skin", skin), Part("eye_left", "eyeball", ball)]
    turn = Rotation.from_euler("xy", [12.0, -20.0], degrees=True).as_matrix()
    frame = mesh.vertices.copy()
    frame[ball] = (mesh.vertices[ball] - centre) @ turn.T + centre
    axes = FaceAxes.of(landmarks)
    # the target is the source's own character here: its eyeball must turn exactly as the source's
    motion = PartMotion(mesh, mesh.vertices, parts, axes, 0.0, mesh, parts, landmarks)
    posed = motion.pose(mesh.vertices[skin][None], frame[None])[0]
    np.testing.assert_allclose(posed[ball], frame[ball], atol=1e-9)
    np.testing.assert_allclose(posed[skin], mesh.vertices[skin], atol=0)


def flat_strip(rows: int, length: float, height: float, along: np.ndarray) -> Mesh:
    """A flat strip of quads, 2 vertices wide along x and ``rows`` long along ``along``, at z = height."""
    i, j = np.meshgrid(np.arange(2), np.arange(rows), indexing="ij")
    vertices = np.column_stack([0.1 * i.ravel(), np.zeros(i.size), np.full(i.size, height)])
    vertices += np.outer(j.ravel() * length / (rows - 1), along)
    v00 = np.arange(rows - 1)
    quads = np.stack([v00, v00 + rows, v00 + rows + 1, v00 + 1], 1)
    return Mesh(vertices, np.full(len(quads), 4), quads.ravel())


def joined(*meshes: Mesh) -> Mesh:
    """Several meshes as one, their vertices one after another (coincident ones left apart)."""
    first = np.cumsum([0] + [m.n_vertices for m in meshes])[:-1]
    return Mesh(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.face_vertex_counts for m in meshes]),
        np.concatenate([m.face_vertex_indices + f for m, f in zip(meshes, first, strict=True)]),
    )


def test_stacked_cards_on_one_root_are_two_sheets_and_a_uv_seam_is_none():
    """Two lash cards starting on one coincident root edge and lying over each other are two sheets;
    a strip split into two by a UV seam (the second half going on past the edge) is one."""
    from stages.core.parts import sheets

    card = flat_strip(4, 1.0, 0.0, np.array([0.0, 1.0, 0.0]))
    over = flat_strip(4, 1.0, 0.0, np.array([0.0, 1.0, 0.3]) / np.linalg.norm([0.0, 1.0, 0.3]))
    stacked = joined(card, over)  # vertices 0 and 4 of each, the root edge, coincide
    assert [len(s) for s in sheets(stacked)] == [8, 8]
    beyond = flat_strip(4, 1.0, 0.0, np.array([0.0, -1.0, 0.0]))  # the strip going on past its root
    assert [len(s) for s in sheets(joined(card, beyond))] == [16]
    folded = flat_strip(4, 1.0, 0.0, np.array([0.0, 0.26, 0.966]))  # folded back 75 degrees past its seam
    assert [len(s) for s in sheets(joined(card, folded))] == [16]
    assert len(find_parts(stacked)) == 1  # welded, the cards are one part


def test_each_card_of_a_part_follows_its_own_card_of_the_source():
    """Stacked cards of a lash strip: each target card's vertices find their partner points on the source
    card matched to it, even where the other card lies closer (closest points alone would mix them)."""
    from stages.core.part_motion import matched_pieces

    along = np.array([0.0, 1.0, 0.0])
    target = joined(flat_strip(5, 1.0, 0.0, along), flat_strip(5, 1.0, 0.02, along))
    partner = joined(flat_strip(5, 1.0, 0.011, along), flat_strip(5, 1.0, 0.031, along))
    closest = cKDTree(partner.vertices).query(target.vertices)[1]
    assert (closest[10:] < 10).all()  # the upper card's closest points lie on the lower partner card
    corners, weights = matched_pieces(target, partner)
    card_of = np.repeat([0, 1], 10)
    assert (card_of[corners[weights > 0]] == card_of[np.nonzero(weights > 0)[0]]).all()
    points = np.einsum("nk,nkd->nd", weights, partner.vertices[corners])
    np.testing.assert_allclose(points - target.vertices, [[0.0, 0.0, 0.011]] * 20, atol=1e-9)


def test_a_wrapped_part_turns_with_the_skin_around_its_root():
    """The wrap deformer: on a skin moved rigidly a bound lash moves by the same rigid motion; where one
    triangle under its root wobbles, the lash turns as the skin around turns, not as that triangle."""
    from stages.core.part_motion import SkinWrap

    skin = quad_grid(12, 10, size=10.0)
    root = 4 * 10 + 4  # an interior vertex
    lash = skin.vertices[root] + np.outer(np.linspace(0.0, 1.0, 6), [0.0, 0.3, 1.0])
    wrap = SkinWrap(skin, lash, np.repeat(lash[:1], 6, axis=0), radius=1.5)
    motion = random_rigid(3)
    moved = skin.vertices @ motion[:3, :3].T + motion[:3, 3]
    np.testing.assert_allclose(wrap.pose(moved[None])[0], lash @ motion[:3, :3].T + motion[:3, 3], atol=1e-9)
    coarse = SkinWrap(skin, lash, np.repeat(lash[:1], 6, axis=0), radius=1e-4)
    # a radius far below the triangles' size (a low-poly head): the triangle's corners still decide
    np.testing.assert_allclose(
        coarse.pose(moved[None])[0], lash @ motion[:3, :3].T + motion[:3, 3], atol=1e-9
    )
    wobbled = skin.vertices.copy()
    wobbled[root + 1] += [0.0, 0.0, 0.5]  # a neighbour of the root: its triangles tilt
    tip = wrap.pose(wobbled[None])[0, -1]
    assert np.linalg.norm(tip - lash[-1]) <= 0.1  # one triangle's frame would swing the tip by ~0.4


def test_a_part_follows_the_sources_own_part_and_its_root_keeps_to_the_skin():
    """A lash-like strip on a lid: where the source has the part too, the target's follows it, bending
    as the source's bends; where the skin's result differs from the source's skin there, the strip's root
    lands on the result's skin and its far end keeps the source's motion."""
    from stages.core.part_motion import FALLOFF, PartMotion
    from stages.datasets.demo import actor

    face = actor()
    landmarks = face.landmarks()
    axes = FaceAxes.of(landmarks)
    lid = int(cKDTree(face.mesh.vertices).query(landmarks.points[37])[1])
    strip = quad_grid(3, 6, size=1.0)  # a strip along y, its vertex 0 on the lid
    strip = strip.with_vertices(strip.vertices * 0.3 * axes.eye_distance / 1.0)
    strip = strip.with_vertices(strip.vertices - strip.vertices[0] + face.mesh.vertices[lid])
    n = face.mesh.n_vertices
    mesh = Mesh(
        np.concatenate([face.mesh.vertices, strip.vertices]),
        np.concatenate([face.mesh.face_vertex_counts, strip.face_vertex_counts]),
        np.concatenate([face.mesh.face_vertex_indices, strip.face_vertex_indices + n]),
    )
    skin, lash = np.arange(n), np.arange(n, mesh.n_vertices)
    parts = [Part("face", "skin", skin), Part("lash", "attached", lash)]
    frame = mesh.vertices.copy()
    along = np.linalg.norm(strip.vertices - strip.vertices[0], axis=1)
    frame[lash, 2] += 0.3 * along**2  # the source's lash curls: no rigid motion or skin wrap gives this
    motion = PartMotion(mesh, mesh.vertices, parts, axes, 0.0, mesh, parts, landmarks)
    posed = motion.pose(frame[skin][None], frame[None])[0]
    np.testing.assert_allclose(posed[lash], frame[lash], atol=1e-9)  # the source's own motion
    # the skin's result moved the lid by 0.02 where the source's did not: the root follows the lid
    result = frame[skin].copy()
    result[lid] += [0.0, 0.0, 0.02]
    posed = motion.pose(result[None], frame[None])[0]
    assert np.linalg.norm(posed[n] - result[lid]) <= 1e-6  # still touching
    far = along > FALLOFF * axes.eye_distance
    assert far.sum() >= 6
    np.testing.assert_allclose(posed[lash[far]], frame[lash[far]], atol=1e-9)


def test_a_remeshed_whole_head_reads_back_as_its_parts_and_follows_the_model(tmp_path):
    """bench_whole_head's remeshed characters (stages.datasets.ict_whole_heads): the skin on another
    topology, every other part as the model has it, written as an OBJ with a name per part."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.core.parts import read_named_mesh
    from stages.datasets.ict_facekit import ICTFaceKit
    from stages.datasets.ict_whole_heads import SKIN_VERTICES, TARGETS, whole_head, write_named_obj

    kit = ICTFaceKit(ICT)
    identity, remeshing = TARGETS["head_h_remeshed"]
    head = whole_head(kit, identity, remeshing)
    write_named_obj(head.mesh, head.face_names, tmp_path / "neutral.obj")
    mesh, names = read_named_mesh(tmp_path / "neutral.obj")
    np.testing.assert_allclose(mesh.vertices, head.mesh.vertices, atol=1e-6)
    model_parts = find_parts(kit.neutral, obj_face_names(kit.model_dir / "generic_neutral_mesh.obj"))
    parts = find_parts(mesh, names)
    assert sorted(p.name for p in parts) == sorted(p.name for p in model_parts)  # 46 pieces, by name
    skin = next(p for p in parts if p.name == "M_Face")
    assert len(skin.vertices) != SKIN_VERTICES  # another topology
    model = kit.vertices(identity=identity)
    np.testing.assert_allclose(head.of_model(model), head.mesh.vertices, atol=1e-3)  # its rest: itself
    assert np.array_equal(head.of_model(model)[-100:], model[-100:])  # the lashes as the model's


def test_vertices_that_coincide_in_the_neutral_move_as_one_point_led_by_the_rigid_part_then_the_skin():
    from stages.core.part_motion import Coincident

    rest = np.array(
        [[0.0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0], [9, 9, 9]]
    )
    parts = [Part("face", "skin", np.array([0, 2])), Part("lash", "attached", np.array([1, 3, 5])),
             Part("eye", "eyeball", np.array([4])), Part("fluid", "attached", np.array([6, 7]))]  # fmt: skip
    moved = rest[None] + np.random.default_rng(3).normal(size=(2, 8, 3))
    joined = moved.copy()
    Coincident(rest, parts).join(joined)
    np.testing.assert_allclose(joined[:, 1], moved[:, 0])  # the skin leads a lash root
    np.testing.assert_allclose(joined[:, [2, 3]], moved[:, [4, 4]])  # an eyeball leads the skin
    np.testing.assert_allclose(joined[:, [5, 6]], moved[:, [5, 6]].mean(1, keepdims=True).repeat(2, 1))
    np.testing.assert_array_equal(joined[:, [0, 4, 7]], moved[:, [0, 4, 7]])  # leaders and loners stay


def test_the_lips_are_told_apart_along_the_skin_where_they_touch():
    """core.parts.lip_sides: ICT's lips touch in the neutral; their inner margins lie together in space
    and on opposite sides."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.core.parts import lip_sides
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    face = kit.face_region()
    landmarks = Landmarks(face.vertices[kit.info["idx_to_landmark_verts"]])
    sides = lip_sides(face, landmarks)
    upper, lower = np.flatnonzero(sides == 1), np.flatnonzero(sides == -1)
    assert len(upper) > 300 and len(lower) > 300
    distance, nearest = cKDTree(face.vertices[lower]).query(face.vertices[upper])
    assert distance.min() < 0.05  # where the lips meet, an upper-lip vertex has a lower-lip one beside it
    marks = kit.info["idx_to_landmark_verts"]
    assert sides[marks[62]] == 1 and sides[marks[66]] == -1 and sides[marks[30]] == 0  # not the nose tip


def test_the_lips_are_told_apart_where_their_inner_points_fall_on_one_vertex():
    """A closed mouth's inner middle points (iBUG 62 and 66) lie together, between the lips, so both may
    lie nearest to one vertex. That vertex seeds neither lip: from a seed of both, every vertex lies as
    far from one lip as from the other, and is given neither (on bench_whole_head's quad-remeshed head a
    lower-lip vertex near the corner then bound to the upper lip and stayed 1.88 cm above the reference
    on a jaw open)."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.core.parts import lip_sides
    from stages.datasets.ict_facekit import ICTFaceKit

    kit = ICTFaceKit(ICT)
    face = kit.face_region()
    marks = kit.info["idx_to_landmark_verts"]
    points = face.vertices[marks]
    apart = lip_sides(face, Landmarks(points))
    closed = points.copy()
    closed[[62, 66]] = (points[62] + points[66]) / 2
    sides = lip_sides(face, Landmarks(closed))
    np.testing.assert_array_equal(sides, apart)  # 82 of the 1,631 vertices with a side lost it before


def test_a_jaw_the_capture_gives_moves_the_lower_teeth_as_given():
    """A capture's jaw.json (stages/retarget.py read_jaw): the target's lower teeth take its motion as it
    is, where a skin-only source's would be read from its skin."""
    from scipy.spatial.transform import Rotation

    from stages.core.part_motion import PartMotion
    from stages.datasets.demo import actor

    face = actor()
    landmarks = face.landmarks()
    below_lips = landmarks.points[57] - [0.0, 0.4, 1.0]
    mesh, skin, teeth = face_with(face.mesh, uv_sphere(8, 5, radius=0.3), below_lips)
    parts = [Part("face", "skin", skin), Part("tooth", "lower_teeth", teeth)]
    motion = PartMotion(mesh, mesh.vertices, parts, FaceAxes.of(landmarks), 0.0, face.mesh, [], landmarks)
    jaw = np.eye(4)
    jaw[:3, :3] = Rotation.from_euler("x", 12.0, degrees=True).as_matrix()
    jaw[:3, 3] = [0.0, -0.3, 0.1]
    posed = motion.pose(mesh.vertices[skin][None], face.mesh.vertices[None], jaw[None])[0]
    np.testing.assert_allclose(posed[teeth], mesh.vertices[teeth] @ jaw[:3, :3].T + jaw[:3, 3], atol=1e-12)


def test_a_bad_jaw_file_is_named_with_what_is_wrong(tmp_path):
    from stages.retarget import read_jaw

    path = tmp_path / "jaw.json"
    scaled = np.diag([1.5, 1.5, 1.5, 1.0])  # a scaling is no rigid motion

    def frames(**given):
        return json.dumps({"frames": {name: np.asarray(m).tolist() for name, m in given.items()}})

    for document, message in (
        ("{", "not a jaw file"),
        (frames(f0=np.eye(4)), "no jaw motion for f1"),
        (frames(f0=np.eye(2), f1=np.eye(2)), "4 x 4 matrix"),
        (frames(f0=np.eye(4), f1=scaled), "the jaw motion of f1 is not a rigid motion"),
    ):
        path.write_text(document)
        with pytest.raises(ValueError, match=message) as raised:
            read_jaw(path, ["f0", "f1"])
        assert str(path) in str(raised.value)
    path.write_text(frames(f0=np.eye(4), f1=np.eye(4)))
    assert read_jaw(path, ["f1", "f0"]).shape == (2, 4, 4)


def test_gums_the_reference_keeps_still_stay_still_beside_its_step_on_a_jaw_open(whole_head):
    """ICT's jaw open moves the front of its gums and tongue with the jaw and keeps the back still, a
    step between neighbouring vertices. A source with parts: the target's gums, fitted onto the
    source's (core.part_motion.fitted_onto), find their partners on the right side of it (before the
    fit 0.30 cm, now 0.08). A skin-only source: the gums take their share of the skull's motion from the
    gum model (core.part_motion.gum_skull_shares), so that none of the 1,287 the reference keeps still
    moves (by the bite's height and the throat's depth: up to 2.32 cm, the tongue's tip above the bite),
    and those that move are where the reference puts them within 6 % of their motion (by height: 11 %)."""
    source, target, parts, result, reference = whole_head
    k = list(EXPRESSIONS).index("jaw_open")
    gums = np.concatenate([p.vertices for p in by_role(parts, "gums")])
    motion = np.linalg.norm(reference[k, gums] - target.vertices[gums], axis=1)
    still = gums[motion < 0.01]
    moved = np.linalg.norm(result[k, still] - target.vertices[still], axis=1)
    if source == "whole-head source":
        assert moved.max() <= 0.15, moved.max()
        return
    assert len(still) > 1000 and moved.max() <= 0.05, (len(still), moved.max())
    error = np.linalg.norm(result[k, gums] - reference[k, gums], axis=1)
    assert error.mean() <= 0.06 * motion.mean(), (error.mean(), motion.mean())


def test_the_open_mouth_model_poses_the_socket_on_a_held_out_face_from_its_skin_and_its_jaw():
    """The open-mouth model (stages/core/mouth_open_model.json) reads the jaw's motion as well as the skin
    the cylinder sees: on the ICT capture's actor, which it was not fitted on, posed on that face's own skin
    and lower teeth, a jaw open leaves its mouth socket 4.1 % of its motion off (measured); the neutral,
    none. The mouth model, off the skin alone, 4.6 %, but through the chain 44 % (docs/method.md)."""
    if not ICT.is_dir():
        pytest.skip(f"ICT FaceKit data not found at {ICT}")
    from stages.core.cylinder import face_frame, hidden_vertices
    from stages.core.part_motion import MOUTH_SKIN_REACH, SkinModel, faces_touching, skin_of
    from stages.core.similarity import rigid_motions
    from stages.datasets.ict_capture import ACTOR
    from stages.datasets.ict_facekit import FACE_REGION_VERTICES, MOUTH_SOCKET_VERTICES, ICTFaceKit

    kit = ICTFaceKit(ICT)
    neutral = kit.neutral.with_vertices(kit.vertices(identity=ACTOR))
    frames = np.stack([neutral.vertices, kit.vertices(identity=ACTOR, expression=EXPRESSIONS["jaw_open"])])
    landmarks = Landmarks(neutral.vertices[kit.info["idx_to_landmark_verts"]])
    hidden = np.flatnonzero(hidden_vertices(kit.face_region(neutral.vertices), face_frame(landmarks)))
    first = neutral.face_vertex_indices[neutral.face_starts]
    seen = skin_of(neutral, np.flatnonzero((first < FACE_REGION_VERTICES) & ~faces_touching(neutral, hidden)))
    socket = SkinModel("mouth_open_model.json", neutral.vertices, neutral, landmarks, seen, [],
                       MOUTH_SOCKET_VERTICES, MOUTH_SKIN_REACH)  # fmt: skip
    assert len(socket.vertices) == len(MOUTH_SOCKET_VERTICES)
    lower_teeth = np.arange(19247, 21451)  # ICT's (its README's vertex ranges)
    jaw = rigid_motions(neutral.vertices[lower_teeth], frames[:, lower_teeth])
    posed = socket.pose(frames, np.repeat(np.eye(4)[None], 2, axis=0), jaw)
    rest = neutral.vertices[socket.vertices]
    assert np.abs(posed[0] - rest).max() <= 1e-9  # a still skin and a still jaw: a still socket
    error = np.linalg.norm(posed[1] - frames[1, socket.vertices], axis=1).mean()
    motion = np.linalg.norm(frames[1, socket.vertices] - rest, axis=1).mean()
    assert motion > 1.0 and error <= 0.06 * motion, error / motion


def test_a_lid_part_moves_by_the_lid_model_card_by_card_as_a_whole_or_not_at_all():
    """A target's piece (a lash card) takes the lid model's points of the model's card matched to it. A
    card lying off the model by more than LID_REACH on the mean keeps the wrap as a whole: taking the
    model for its near half only, a card of another character's lashes would tear."""
    from stages.core.part_motion import LID_REACH, model_rows

    along = np.linspace(0.0, 0.1, 11)
    card = np.column_stack([along, np.zeros(11), np.zeros(11)])
    places = np.vstack(
        [np.column_stack([card, np.zeros(11)]), np.column_stack([card + [0, 0.05, 0], np.ones(11)])]
    )
    near = card + [0, 0, 0.005]  # onto the first card
    drifting = card + [0, 0.05, 0]
    drifting[5:, 2] += 3 * LID_REACH  # its far half: 0.07 off on the mean
    units = np.vstack([near, drifting])
    rows, vertices = model_rows(
        [np.arange(11), np.arange(11, 22)], np.zeros(0, dtype=np.int64), units, places, 0.02
    )
    assert list(vertices) == list(range(11)) and list(rows) == list(range(11))


def test_the_mouth_socket_does_not_fold_on_a_smile(whole_head):
    """A skin-only source's smile: the mouth socket, held to guides just behind the lips as their corners
    went back, folded, 314 of its faces flipped (the reference's: none). The mouth model
    (core.part_motion.SkinModel) guides it while the jaw stays near the bite: 51, nearly all on the seam
    with the inner lips, which follow the source's own; 14 with the model yielding to them by half there
    (core.part_motion.MOUTH_MODEL_YIELD)."""
    from stages.datasets.ict_facekit import MOUTH_SOCKET_VERTICES
    from stages.evaluation.metrics import triangle_geometry

    _, target, _, result, _ = whole_head
    k = list(EXPRESSIONS).index("smile_brows")
    triangles = target.triangles()
    in_socket = np.isin(triangles, MOUTH_SOCKET_VERTICES).all(1)
    area, normal = triangle_geometry(target.vertices, triangles)
    _, posed = triangle_geometry(result[k], triangles)
    flipped = in_socket & (area > 1e-12) & (np.einsum("ij,ij->i", normal, posed) < 0)
    assert flipped.sum() <= 25, flipped.sum()


def test_skin_bound_far_from_the_resampled_target_has_no_partner_there():
    """Skin the cylinder sees but the resampled target does not reach (the eye sockets' corners, the
    head's back at the cylinder's seam) bound up to 2.5 cm away on ICT's heads and took that place's
    motion: it moves as the skin the cylinder cannot see instead (retarget.unpartnered). So does skin
    bound to faces that come from the source's other parts."""
    from stages.retarget import SkinBinding, unpartnered

    resampled = quad_grid(12, 10, size=10.0)  # on z = 0; the reduced source is the same grid
    kept = np.arange(resampled.n_vertices)
    correspondence = (resampled, kept, resampled)
    skin = quad_grid(12, 10, size=10.0)
    lifted = skin.vertices.copy()
    lifted[5, 2] = 2.0  # one vertex 2 above the surface, the rest on it
    far = unpartnered(SkinBinding.of(skin, lifted, correspondence), kept, None, reach=0.5)
    assert far.tolist() == [k == 5 for k in range(skin.n_vertices)]
    # the source's skin is all but the grid's first row: the skin above that row has no skin partner
    first_row = np.flatnonzero(resampled.vertices[:, 1] == resampled.vertices[:, 1].min())
    source_skin = np.setdiff1d(kept, first_row)
    elsewhere = unpartnered(SkinBinding.of(skin, skin.vertices, correspondence), kept, source_skin, reach=0.5)
    assert elsewhere[first_row].all() and elsewhere.sum() < 2 * len(first_row)


def test_skin_over_a_curtain_of_the_resampled_target_binds_past_it():
    """Where a chin overhangs the neck the resampled target hangs a curtain from one to the other,
    triangles stretched many times their source's (retarget.curtain_triangles), and the jaw line bound to
    it stayed with the neck. Here a strip of the grid stretched 8 times along its width: skin over it binds
    to the surface beside it, where it bound to the strip itself."""
    from stages.core.landmarks import closest_points
    from stages.retarget import SkinBinding, curtain_triangles

    source = quad_grid(12, 10, size=10.0)
    column = np.arange(source.n_vertices) // 10
    stretched = source.vertices.copy()
    stretched[column >= 6, 0] += 8.0  # columns 5 and 6 now 8.9 apart: the strip between them a curtain
    resampled = source.with_vertices(stretched)
    triangles = resampled.triangles()
    strip = (column[triangles].min(1) == 5) & (column[triangles].max(1) == 6)
    assert curtain_triangles(source, resampled).tolist() == strip.tolist()
    skin = stretched.copy()
    skin[column == 5, 0] += 2.0  # column 5 of the skin lies over the strip, 2 from its near edge
    over = np.flatnonzero(column == 5)
    _, corners, _ = closest_points(resampled, skin[over])
    assert (column[corners] == 6).any(axis=1).all()  # the strip is the closest surface
    correspondence = (source, np.arange(source.n_vertices), resampled)
    binding = SkinBinding.of(source.with_vertices(skin), skin, correspondence)
    assert (column[binding.corners[over]] <= 5).all()
