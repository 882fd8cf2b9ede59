"""How a character's parts move once VTC has moved its skin (see core/parts.py for the roles).

- The skull and the jaw move rigidly: their motion is the source's own rigid
  motion, from its upper and lower teeth where it has them. Without teeth the
  skull stays (a face capture is stabilised), and the jaw follows the rigid
  motion of the source's chin.
- Eyeballs and upper teeth move with the skull; lower teeth and the tongue
  with the jaw; gums by a model of which of them ICT's jaw open moves
  (gum_skull_shares), else by their side of the bite, blended across a
  narrow band.
  Where the source has eyeballs, each target eyeball also turns as the
  source's eyeball of that side turns within the skull (gaze).
- Gums, a tongue and attached parts follow the source's own part of the same
  role there (the nearest one, within MATCH_RADIUS) where the source has one:
  each vertex takes the displacement of its closest point on that part (on the
  matching sheet of it: a lash card on its own card), so a tongue bends and
  lashes sweep as the source's do. Where such a part touches
  the skin, it is shifted by what its roots miss of the skin, so that it keeps
  touching it.
- Skin that the cylinder cannot see (the mouth bag, the inner lips, the eye
  sockets) has no partner in the paper's correspondence, so VTC can only guess
  it from the visible skin around it. It follows the source's own hidden skin
  where that is near (an inner lip, its own lip's), as a followed part does,
  else the skull or the jaw by its side of the bite, as gums do; the guide
  fades in from the visible skin, so the lips' outer surface stays VTC's.
- Attached parts without a partner follow the skin like a wrap deformer: each
  vertex is bound in the neutral where its part's nearest root (a vertex
  touching the skin) meets the skin, its offset turned as the skin around
  there turns, so a vertex that touches the skin keeps touching it.

Everything here is in the source's frame (the target aligned onto the source).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from stages.core.contacts import RigidObstacle, apart_groups, is_closed
from stages.core.cylinder import CylinderFrame, hidden_vertices
from stages.core.landmarks import ClosestPoints, Landmarks, closest_points
from stages.core.mesh_io import Mesh
from stages.core.parts import FaceAxes, Part, on_other_lip, sheets, sub_mesh, weld_map
from stages.core.similarity import rigid_motions, similarity_transform
from stages.core.vtc import Tents, factorize_spd

JAW_LANDMARKS = (7, 8, 9)  # the chin
REGION_RADIUS = 0.15  # skin within this many eye distances of those points
TOUCHING = 1e-6  # a part touches the skin where it comes this close, as a fraction of the mesh's size
GUM_BAND = 0.05  # gums blend from the skull's motion to the jaw's over this height (eye distances)
# and over this depth behind the teeth (skull_shares): ICT's own step there spiked as GUM_BAND does (a
# skin-only source, three heads: 0.05 gave 12-22 spikes more than none, 0.2 gave 4-12 fewer)
THROAT_BAND = 0.2
GUM_FIT_ROUNDS = 20  # ICP rounds fitting a target's gums onto the gum model (gum_skull_shares)
MATCH_RADIUS = 0.25  # a source part partners a target part whose centre is this close (eye distances)
FALLOFF = 0.05  # a root's correction fades out this far along its part, a third of a lash (eye distances)
FOLLOWING_ROLES = ("gums", "tongue", "attached")  # the roles that follow a source partner where found
# Hidden skin follows the source's hidden skin up to 1.5 HIDDEN_MATCH away (fully within half of it), its
# guide fading in over HIDDEN_FADE from the visible skin (eye distances; bench_whole_head measured both).
HIDDEN_MATCH = 0.1
HIDDEN_FADE = 0.05
# Hidden skin within BONE_REACH of a bone (teeth, eyeballs, gums, tongue) takes its motion, fading out by
# twice that (eye distances: ICT's mouth socket lies within 0.15 of its teeth and gums, eye sockets 0.03)
BONE_REACH = 0.2
# How firmly hidden skin keeps to its guide against its neighbours (HiddenSkin), against a vertex's 4-6
# neighbours: the source's own hidden skin, and a bone (which the skin does not follow as one piece);
# bench_whole_head tried 0.1-10 for each
FOLLOW_STIFFNESS = 1.0
BONE_STIFFNESS = 0.1
THROAT_STIFFNESS = 0.3
GUIDE_FLOOR = 1e-6  # and to VTC's guess where no guide is: what keeps a piece hidden all round solvable
CONTACT_ROUNDS = 3  # collision passes: a vertex pushed out of one tooth may land in its neighbour
JAW_RAMP = 2.0  # degrees of opening over which the jaw's motion fades in from the bite (without_closing)
# A part's vertex this close to a point of the lid model takes its motion, a hidden skin vertex this close
# to its eye socket (eye distances; SkinModel: ICT's lids' parts lie up to 0.013 from it on ict_b, its eye
# sockets up to 0.026). The skin's reach is the shorter: with 0.04, the hidden skin inside the lids took
# the sockets' motion and the head crossed itself more (ict_b, skin-only source, on a blink: 7,891 triangles
# against 7,847).
LID_REACH = 0.04
LID_SKIN_REACH = 0.02
MOUTH_SKIN_REACH = 0.08  # the mouth model's (ICT's mouth socket lies up to 0.064 from it on ict_b)
# The mouth socket has two models (SkinModel): the mouth model, read off the skin alone, while the jaw stays
# near the bite, and the open-mouth model, which reads the jaw's motion too (jaw_terms), as it opens, over
# these degrees of opening. Over a whole jaw open the mouth model sent the socket through the teeth
# (bench_whole_head, eight heads: the head crossing itself on 8,027 triangles against the reference's
# 7,228); on a smile it keeps the socket from folding (ict_b, skin only: 51 flipped faces against 314).
MOUTH_MODEL_OPENING = (2.0, 8.0)
# Where the source's own hidden skin (its inner lips) nears, the open-mouth model's guide gives way to it
# wholly (HiddenSkin's yielding), the mouth model's by this share. Not yielding, the mouth model left a step
# between the socket it guides and the inner lips the source guides: on a smile (skin-only source, six
# heads of bench_whole_head on the model's mesh, median and worst head) 49 and 54 faces flipped over the
# reference's, nearly all on that seam. Yielding by 0.25, 0.5, 0.75 and wholly: 29.5 and 43, 8.5 and 24,
# 1.5 and 24, 23.5 and 44, the socket 9.9 and 13.9 % of its motion off before, then 10.6 and 15.1, 11.9
# and 16.3, 13.3 and 17.6, 14.8 and 19.0 %.
MOUTH_MODEL_YIELD = 0.5
# A lid part's motion is the wrap's at its roots and the lid model's from LID_RAMP along it (eye
# distances, about half a lash's length; :func:`lid_ramps`). The lid model's lashes alone, their roots kept
# on the skin, went through the lids: the whole head crossed itself in 7,971 triangles on a blink against
# the reference's 7,786 (ict_b, skin-only source). Over bench_whole_head's six heads on the model's mesh
# (skin-only source, blink; median and worst head), ramps of 0.1, 0.085, 0.075, 0.07 and 0.05 left the
# lashes 16.9 and 19.5, 14.4 and 17.0, 12.6 and 15.4, 11.9 and 14.7, 9.3 and 12.1 % of their motion off,
# and the head crossed itself on -124 and +21, -102 and -21, -70 and 0, -64 and +50, -70 and +109
# triangles against the reference (ict_b at 0.075: 13.9 %, 7,773 triangles against 7,786)
LID_RAMP = 0.075
WRAP_RADIUS = 0.03  # a wrapped part turns as the skin within twice this turns (eye distances: 0.25 cm on ICT)
FLAT_PATCH = 0.01  # the posed normal's share in a wrap patch's turn, where the patch says nothing (SkinWrap)
POLAR_ROUNDS = 6  # Newton rounds for a rotation factor: 6e-15 from SVD's on ICT's lids (4: 1e-5)
MATCH_CANDIDATES = 8  # pieces of a partner a piece is matched against: those with the nearest centres
FIT_ROUNDS = 20  # ICP rounds fitting a followed part onto its source partner (fitted_onto)
BENDING_STIFFNESS = (50.0, 20.0, 10.0, 5.0)  # and then its bending, stiff to supple (fitted_onto)
BENDING_ROUNDS = 3
# The hidden skin's partners are the closest points on the source's own hidden skin of where the target's
# skin is bent to onto the source's (hidden_partner_points): its visible vertices held to their
# correspondence, its hidden ones drawn to the source's hidden skin by this much times how near that is
# (``follow``). Over six heads of bench_whole_head on the model's mesh, six frames, in-process, trusted 1, 2
# and 5 against no fit: with a source with parts, the worst skin vertex 0.851 cm -> 0.838, 0.763, 0.763,
# what the reference keeps still 0.251 -> 0.198, 0.207, 0.221 cm, the eye sockets on a blink (worst head)
# 35.7 % of their motion off -> 26.0, 26.9, 29.7 %, flipped faces over all frames 2,613 -> 2,562, 2,547,
# 2,551; with a skin-only source, the worst skin vertex 0.852 -> 0.837, 0.763, 0.763, flipped faces
# 2,308 -> 2,256, 2,233, 2,269, its eye sockets 27.5 -> 30.0, 30.4, 30.6 % off. Drawn to the source's
# whole skin instead (trusted 2): those eye sockets 34.5 %.
HIDDEN_FIT_TRUST = 2.0


def transform_points(matrices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (V, 3) moved by each of N 4 x 4 matrices: (N, V, 3)."""
    if (matrices == np.eye(4)).all():  # a stabilised capture's skull: nothing to multiply
        return np.broadcast_to(points, (len(matrices), *points.shape))
    # matmul rather than einsum: BLAS, several times faster on a whole head's interior (measured)
    return points @ matrices[:, :3, :3].transpose(0, 2, 1) + matrices[:, None, :3, 3]


def fast_index(indices: np.ndarray):
    """Indices as a slice where they count up one by one: numpy copies through a slice many times faster
    than through an index array (a whole head's skin into the frames: 0.04 against 0.57 ms per frame)."""
    if len(indices) > 1 and (np.diff(indices) == 1).all():
        return slice(int(indices[0]), int(indices[-1]) + 1)
    return indices


class SurfacePoints:
    """Points fixed on a mesh's triangles by barycentric weights, evaluated on many frames at once.

    A sparse matrix rather than a gather of each point's corners: on a whole head's hidden skin the
    gather and the batched 3 x 3 products took 3.6 ms per batch of 7 frames (measured)."""

    def __init__(self, corners: np.ndarray, weights: np.ndarray):
        import scipy.sparse as sp

        # over the corner vertices alone, so that a frame's other vertices are never copied
        self.used, columns = np.unique(corners, return_inverse=True)
        rows = np.repeat(np.arange(len(corners)), corners.shape[1])
        shape = (len(corners), len(self.used))
        self.matrix = sp.csr_matrix((weights.ravel(), (rows, columns.ravel())), shape=shape)

    def on(self, frames: np.ndarray) -> np.ndarray:
        """(N, V, 3) -> (N, P, 3)."""
        n = len(frames)
        # np.take: some 2.5 times faster than frames[:, self.used] (measured on a whole head)
        flat = np.take(frames, self.used, axis=1).transpose(1, 0, 2).reshape(len(self.used), 3 * n)
        return (self.matrix @ flat).reshape(-1, n, 3).transpose(1, 0, 2)


@dataclass
class RigidRegion:
    """A region of the source whose rigid motion per frame is wanted."""

    vertices: np.ndarray  # source vertex indices

    def motions(self, neutral: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(N, 4, 4): the region's rigid motion from the neutral to each frame."""
        if len(self.vertices) < 3:  # nothing to follow: no motion
            return np.repeat(np.eye(4)[None], len(frames), axis=0)
        return rigid_motions(neutral[self.vertices], np.take(frames, self.vertices, axis=1))


def motion_terms(axes: FaceAxes, centre: np.ndarray, rest: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """(N, 6): the rigid motions taking ``rest`` (P, 3, in the face's axes) to each of ``moved`` (N, P, 3,
    in the source's frame), as its rotation vector and where it takes ``centre`` less ``centre``, in the
    face's axes (JawFromSkin)."""
    from scipy.spatial.transform import Rotation

    fit = rigid_motions(rest, axes.local(moved))
    turn = Rotation.from_matrix(fit[:, :3, :3]).as_rotvec()
    return np.concatenate([turn, fit[:, :3, :3] @ centre + fit[:, :3, 3] - centre], axis=1)


@cache
def fitted_model(name: str) -> dict:
    """A model fitted on ICT FaceKit by workflow/scripts/fit_jaw_model.py, shipped in stages/core/:
    ``jaw_model.json`` (:class:`JawFromSkin`, and the throat's depth), ``gum_model.json``
    (:func:`gum_skull_shares`)."""
    import json
    from importlib import resources

    return json.loads(resources.files("stages.core").joinpath(name).read_text())


REGION_SIDES = {"eyes": (-1, 1), "mouth": (1,)}  # the sides a region model (SkinModel) is taken on


def region_units(landmarks: Landmarks, region: str, side: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Where a region model (:class:`SkinModel`) measures its region from, and a matrix that turns
    offsets from there into the face's axes in eye distances (core.parts.FaceAxes):
    ``units = (points - origin) @ matrix.T``. ``eyes``: the middle of an eye's corners (iBUG 68: 36 and 39
    on the subject's right, side -1; 42 and 45 on the left), the right eye mirrored onto the left;
    ``mouth``: the middle of the mouth's corners (48 and 54)."""
    axes = FaceAxes.of(landmarks)
    corners = {"eyes": [36, 39] if side < 0 else [42, 45], "mouth": [48, 54]}[region]
    mirror = np.diag([float(side), 1.0, 1.0])
    return landmarks.points[corners].mean(0), mirror @ axes.axes / axes.eye_distance


def skull_shares(local: np.ndarray, bite: float, teeth_back: float | None) -> np.ndarray:
    """Per point (in the face's axes, core.parts.FaceAxes), how much it moves with the skull, 1, rather
    than with the jaw, 0: above the bite (blended over GUM_BAND), and behind the teeth farther than the
    throat depth of jaw_model.json (over THROAT_BAND). ICT's jaw open keeps still what lies behind the last
    teeth at any height (its tongue's root, the mouth socket's back wall), which by height alone went
    down with the jaw (workflow/scripts/fit_jaw_model.py fits the depth). A skin-only source on a jaw
    open, three heads: the gums 13.5-19.8 % of their motion off -> 11.1-16.9 %, the mouth socket 40-42 %
    -> 36-38 %, its skin the reference keeps still moving up to 0.37-0.44 cm -> 0.17-0.21 cm.
    ``teeth_back``: the depth of the teeth's back (None: no teeth, by height alone)."""
    shares = np.clip((local[:, 1] - bite) / GUM_BAND + 0.5, 0, 1)
    if teeth_back is None:
        return shares
    return np.maximum(shares, throat_shares(local, teeth_back))


def throat_shares(local: np.ndarray, teeth_back: float) -> np.ndarray:
    """Per point (in the face's axes), how far it lies behind the throat depth (:func:`skull_shares`), 1,
    where ICT's jaw open keeps everything still, rather than in front of it, 0 (over THROAT_BAND)."""
    behind = teeth_back - local[:, 2] - fitted_model("jaw_model.json")["throat"]["behind the teeth"]
    return np.clip(behind / THROAT_BAND + 0.5, 0, 1)


def teeth_frame(local_teeth: np.ndarray, bite: float) -> tuple[np.ndarray, float]:
    """Where the mouth's interior is measured from (core.parts.FaceAxes units): the teeth's middle from
    side to side, the bite, their front; and its unit, the teeth's width, since gums scale with the teeth
    they hold rather than with the eyes."""
    middle = (local_teeth[:, 0].max() + local_teeth[:, 0].min()) / 2
    origin = np.array([middle, bite, local_teeth[:, 2].max()])
    return origin, float(np.ptp(local_teeth[:, 0]))


def gum_skull_shares(local_gums: np.ndarray, local_teeth: np.ndarray, bite: float) -> np.ndarray:
    """Per gum vertex (in the face's axes), how much it moves with the skull rather than with the jaw,
    from the gum model (gum_model.json): ICT's gums and tongue in teeth units (:func:`teeth_frame`), each
    point with its share of the skull's motion on ICT's jaw open (workflow/scripts/fit_jaw_model.py).
    The target's gums are fitted onto the model's points (a similarity, GUM_FIT_ROUNDS rounds of closest
    points) and each vertex takes its closest point's share.

    Why a model: no rule of height and depth splits ICT's gums and tongue by what moves them. The tongue's
    tip lies above the bite yet goes down with the jaw, and its back, behind the teeth, goes down while
    the palate beside it stays; by height and the throat's depth (skull_shares), a skin-only source's jaw
    open moved gums the reference keeps still up to 2.4 cm (bench_whole_head, eight heads)."""
    from scipy.spatial import cKDTree

    rows = np.asarray(fitted_model("gum_model.json")["points and skull shares"])
    points, shares = rows[:, :3], rows[:, 3]
    origin, width = teeth_frame(local_teeth, bite)
    fitted = (local_gums - origin) / width
    tree = cKDTree(points)
    for _ in range(GUM_FIT_ROUNDS):
        fit = similarity_transform(fitted, points[tree.query(fitted)[1]], scale=True)
        fitted = fitted @ fit[:3, :3].T + fit[:3, 3]
    return shares[tree.query(fitted)[1]]


class JawFromSkin:
    """The jaw's rigid motion read from a skin-only source's skin: an explicit model of how the skin
    slides over the jaw, fitted on ICT FaceKit (``stages/core/jaw_model.json``, made by
    ``workflow/scripts/fit_jaw_model.py``; docs/method.md has its figures).

    The skin does not move rigidly with the bone under it: on ICT's jaw open the chin turns less than
    the lower teeth, so the chin's own rigid motion left the teeth 0.37-0.40 cm off on nine people. The
    features are the rigid motions of the skin around the chin and around the model's other regions,
    each as a rotation vector and the displacement it gives the chin's centre, in the face's own axes
    and eye distances (core.parts.FaceAxes), so that one model serves any face's size and pose; the
    jaw's motion, in the same terms, is linear in them. A still skin gives a still jaw."""

    def __init__(self, neutral: np.ndarray, skin: np.ndarray, landmarks: Landmarks, axes: FaceAxes,
                 model: dict | None = None):  # fmt: skip
        """``model``: ``regions`` (iBUG 68 points, the chin's first) and ``coefficients`` (6 per region,
        6); by default the fitted one."""
        model = fitted_model("jaw_model.json") if model is None else model
        self.coefficients = np.asarray(model["coefficients"], dtype=np.float64)
        self.axes = axes
        self.regions = [skin_region(neutral, skin, landmarks, which, axes) for which in model["regions"]]
        self.centre = axes.local(neutral[self.regions[0]].mean(0)[None])[0]
        self.rest = [axes.local(neutral[region]) for region in self.regions]

    def features(self, frames: np.ndarray) -> np.ndarray:
        """(N, 6 per region): each region's rigid motion from the neutral, as (rotation vector, where it
        takes the chin's centre less the centre), in the face's axes."""
        terms = [motion_terms(self.axes, self.centre, rest, np.take(frames, region, axis=1))
                 for region, rest in zip(self.regions, self.rest, strict=True)]  # fmt: skip
        return np.concatenate(terms, axis=1)

    def motions(self, neutral: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(N, 4, 4): the jaw's rigid motion per frame, in the source's frame (``neutral``: unused, as
        :meth:`RigidRegion.motions` takes it)."""
        from scipy.spatial.transform import Rotation

        jaw = self.features(frames) @ self.coefficients
        turn = Rotation.from_rotvec(jaw[:, :3]).as_matrix()  # in the face's axes
        shift = self.centre + jaw[:, 3:] - turn @ self.centre
        axes, scale, origin = self.axes.axes, self.axes.eye_distance, self.axes.origin
        out = np.repeat(np.eye(4)[None], len(frames), axis=0)
        out[:, :3, :3] = axes.T @ turn @ axes  # back to the source's frame
        out[:, :3, 3] = origin + scale * shift @ axes - out[:, :3, :3] @ origin
        return out


def jaw_turn(skull: np.ndarray, jaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The jaw's motions relative to the skull (N, 4, 4), and their turns as rotation vectors (N, 3)."""
    from scipy.spatial.transform import Rotation

    relative = np.linalg.inv(skull) @ jaw
    return relative, Rotation.from_matrix(relative[:, :3, :3]).as_rotvec()


JAW_TERMS = 6  # a region model's terms of the jaw's motion (jaw_terms)


def jaw_terms(relative: np.ndarray, origin: np.ndarray, to_units: np.ndarray) -> np.ndarray:
    """(N, JAW_TERMS): the jaw's motions within the skull (N, 4, 4; :func:`jaw_turn`) in a region's units
    (SkinModel): the turn as a rotation vector, and where it takes the region's ``origin`` less the origin;
    ``to_units``: offsets -> the region's units (a scaled rotation, no mirror)."""
    from scipy.spatial.transform import Rotation

    scale = np.cbrt(np.linalg.det(to_units))
    turns = Rotation.from_matrix(relative[:, :3, :3]).as_rotvec() @ to_units.T / scale
    shifts = (relative[:, :3, :3] @ origin + relative[:, :3, 3] - origin) @ to_units.T
    return np.concatenate([turns, shifts], axis=1)


def without_closing(skull: np.ndarray, jaw: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The jaw's motions (N, 4, 4), held at the neutral's bite where they would close it further.

    In the neutral the teeth meet, so a jaw cannot close past it; yet a skin-only source's chin reads a
    smile as a 7 degree closing (measured), which drove the lower teeth 0.33 cm into the upper ones.
    Relative to the skull, a jaw turning about ``axis`` (opening positive) by less than JAW_RAMP degrees
    has its whole motion scaled down with the turn, to none (the skull's) at no opening or a closing: no
    jump between frames, and openings beyond the ramp keep their motion as measured."""
    from scipy.spatial.transform import Rotation

    relative, turn = jaw_turn(skull, jaw)
    share = np.clip(np.degrees(turn @ axis) / JAW_RAMP, 0.0, 1.0)
    if (share == 1.0).all():
        return jaw
    scaled = np.repeat(np.eye(4)[None], len(jaw), axis=0)
    scaled[:, :3, :3] = Rotation.from_rotvec(share[:, None] * turn).as_matrix()
    scaled[:, :3, 3] = share[:, None] * relative[:, :3, 3]
    return skull @ scaled


def mouth_model_share(opening: np.ndarray) -> np.ndarray:
    """Per frame, the mouth model's share of the mouth socket's guide against the open-mouth model's, from
    the jaw's ``opening`` (degrees about the hinge, :func:`jaw_turn`): 1 below MOUTH_MODEL_OPENING[0] (or a
    closing), none past [1]."""
    first, last = MOUTH_MODEL_OPENING
    return np.clip((last - opening) / (last - first), 0.0, 1.0)


def positions_in(values: np.ndarray, within: np.ndarray) -> np.ndarray:
    """Where each of ``values`` stands in ``within`` (unsorted, distinct, holding them all)."""
    order = np.argsort(within)
    return order[np.searchsorted(within[order], values)]


def skin_region(neutral: np.ndarray, skin: np.ndarray, landmarks: Landmarks, which, axes: FaceAxes):
    """Source skin vertices within REGION_RADIUS of the given landmarks."""
    from scipy.spatial import cKDTree

    tree = cKDTree(neutral[skin])
    found = tree.query_ball_point(landmarks.points[list(which)], REGION_RADIUS * axes.eye_distance)
    return skin[np.unique(np.concatenate([np.asarray(f, dtype=np.int64) for f in found]))]


def role_vertices(parts: list[Part], *roles: str) -> np.ndarray:
    """The vertices of every part with one of ``roles``, sorted."""
    chosen = [p.vertices for p in parts if p.role in roles]
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, dtype=np.int64)


def eyeball_of_side(parts: list[Part], axes: FaceAxes, vertices: np.ndarray, side: int) -> np.ndarray:
    """The eyeball vertices on the subject's right (side -1) or left (+1); empty where there is none."""
    chosen = [p.vertices for p in parts if p.role == "eyeball"]
    chosen = [v for v in chosen if np.sign(axes.local(vertices[v]).mean(0)[0]) == side]
    return np.sort(np.concatenate(chosen)) if chosen else np.zeros(0, dtype=np.int64)


def on_skin(vertices: np.ndarray, skin: np.ndarray) -> np.ndarray:
    """(V,): which vertices lie on the skin (within TOUCHING of the mesh's size)."""
    from scipy.spatial import cKDTree

    size = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    return cKDTree(vertices[skin]).query(vertices)[0] <= TOUCHING * size


def attachment_anchors(
    vertices: np.ndarray, touching_skin: np.ndarray, attached_parts: list[np.ndarray]
) -> np.ndarray:
    """Per attached vertex (in sorted order), the point that binds it to the skin: the nearest of its
    part's vertices that touch the skin (its roots), or itself where the part touches nowhere."""
    from scipy.spatial import cKDTree

    anchor = {}
    for part in attached_parts:
        touching = part[touching_skin[part]]
        if len(touching) == 0:
            anchor.update(zip(part.tolist(), vertices[part], strict=True))
            continue
        nearest = cKDTree(vertices[touching]).query(vertices[part])[1]
        anchor.update(zip(part.tolist(), vertices[touching[nearest]], strict=True))
    return np.array([anchor[v] for v in sorted(anchor)])


def skin_of(mesh: Mesh, skin_faces: np.ndarray) -> Mesh:
    """The mesh's skin faces alone, on all of its vertices (so that its vertex numbers stay)."""
    starts, counts = mesh.face_starts[skin_faces], mesh.face_vertex_counts[skin_faces]
    pieces = [mesh.face_vertex_indices[s : s + c] for s, c in zip(starts, counts, strict=True)]
    return Mesh(mesh.vertices, counts, np.concatenate(pieces))


def faces_touching(mesh: Mesh, vertices: np.ndarray) -> np.ndarray:
    """Per face of ``mesh``, whether one of its corners is among ``vertices``: with the cylinder's hidden
    vertices, the faces a region model's handles must not bind to (VTC does not move them)."""
    corner_face = np.repeat(np.arange(mesh.n_faces), mesh.face_vertex_counts)
    corners = np.isin(mesh.face_vertex_indices, vertices).astype(float)
    return np.bincount(corner_face, corners, minlength=mesh.n_faces) > 0


def cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Cross products of vectors given components first, (3, ...): several times faster than np.cross's
    components-last on small batches (the wrap deformer's)."""
    return np.array([u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]])


def polar_rotations(first: np.ndarray, second: np.ndarray, third: np.ndarray, rounds: int = POLAR_ROUNDS):
    """The rotation factor of 3 x 3 matrices of positive determinant given by their columns, each (3, ...)
    (components first), as its three columns: Newton's iteration with determinant scaling (Higham),
    X <- (g X + (g X)^-T) / 2 with g = |det X|^(-1/3), the inverse written out with cross products. A batch
    costs a few array operations: numpy's batched SVD took 0.9 ms per frame on ICT's lashes (185
    places), this 0.15 ms."""
    for _ in range(rounds):
        cofactors = cross(second, third), cross(third, first), cross(first, second)
        det = np.sum(first * cofactors[0], axis=0)
        scale = np.abs(det) ** (-1.0 / 3.0)
        inverse, scale = 0.5 / (scale * det), 0.5 * scale
        first, second, third = (
            scale * x + inverse * c for x, c in zip((first, second, third), cofactors, strict=True)
        )
    return first, second, third


def lid_ramps(aligned: np.ndarray, touching_skin: np.ndarray, parts: list[np.ndarray], reach: float):
    """Per vertex of ``parts`` (in their order), the lid model's (:class:`SkinModel`) share of its motion
    against the wrap's: its distance from its part's nearest root (a vertex on the skin) over ``reach``,
    at most 1; 1 for a part that touches no skin."""
    from scipy.spatial import cKDTree

    ramps = []
    for vertices in parts:
        roots = vertices[touching_skin[vertices]]
        if len(roots) == 0:
            ramps.append(np.ones(len(vertices)))
            continue
        distance = cKDTree(aligned[roots]).query(aligned[vertices])[0]
        ramps.append(np.clip(distance / reach, 0.0, 1.0))
    return np.concatenate(ramps)


def model_rows(pieces: list[np.ndarray], hidden: np.ndarray, units: np.ndarray, places: np.ndarray,
               skin_reach: float):  # fmt: skip
    """(rows, vertices): a region model's row for each target vertex it moves, and those vertices.

    ``units``: every target vertex in the region's units (:func:`region_units`); ``places``: the model's
    points (place, then sheet: ICT's piece it lies on, -1 on skin). Each piece of a part (a sheet,
    core.parts: one lash strip) is matched to one of the model's sheets, one to one (the Hungarian method
    over the MATCH_CANDIDATES with the nearest middles, by the mean closest-point distance), and its
    vertices take their closest points on it: by closest point alone, half of ICT's own lash vertices took
    a neighbouring card's point, and the lashes crossed each other 10 % more (ict_b on a blink). Hidden
    skin takes its closest point of the model's skin. A piece whose vertices lie farther than LID_REACH
    from their points on the mean keeps its other rule, as a whole (split, a card would tear), and so
    does a hidden vertex farther than ``skin_reach`` from its point."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    sheet = places[:, 3].astype(np.int64)
    rows, vertices = [], []
    skin = np.flatnonzero(sheet < 0)
    if len(hidden) and len(skin):
        distance, nearest = cKDTree(places[skin, :3]).query(units[hidden])
        rows.append(skin[nearest][distance <= skin_reach])
        vertices.append(hidden[distance <= skin_reach])
    ids = np.unique(sheet[sheet >= 0])
    members = [np.flatnonzero(sheet == i) for i in ids]
    if pieces and members:
        trees = [cKDTree(places[m, :3]) for m in members]
        middles = cKDTree(np.array([places[m, :3].mean(0) for m in members]))
        # the pieces about this region (the other eye's lie some 0.6 eye distances off)
        near = [p for p in pieces if middles.query(units[p].mean(0))[0] <= 5 * LID_REACH]
        k = min(MATCH_CANDIDATES, len(members))
        candidates = middles.query(np.array([units[p].mean(0) for p in near]).reshape(-1, 3), k=k)[1]
        cost = np.full((len(near), len(members)), 1e30)
        found = {}
        for i, piece in enumerate(near):
            for j in np.atleast_1d(candidates[i]):
                distance, nearest = trees[j].query(units[piece])
                found[i, j] = distance, members[j][nearest]
                cost[i, j] = distance.mean()
        for i, j in zip(*linear_sum_assignment(cost), strict=True):
            # a piece moves by the model as a whole or not at all: split, a card would tear
            if (i, j) in found and cost[i, j] <= LID_REACH:
                rows.append(found[i, j][1])
                vertices.append(near[i])
    if not rows:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(rows), np.concatenate(vertices)


class SkinModel:
    """Parts and hidden skin moved by the visible skin around them, through a region model fitted on ICT
    FaceKit (workflow/scripts/fit_region_models.py; docs/method.md has its figures), for a source without
    them: the *lid model* (``lid_model.json``: lashes, eye meshes, eye sockets) and the *mouth model*
    (``mouth_model.json``: the mouth socket while the jaw is near closed, ``mouth_open_model.json`` as it
    opens, from the skin and the jaw: :func:`jaw_terms`; MOUTH_MODEL_OPENING).

    A model holds ICT's parts and hidden skin of its region as points in the region's units
    (:func:`region_units`; both eyes as the left one), visible skin points around them (its *handles*)
    and a linear map from the handles' motion to each point's: the handles' displacements, in those
    units, projected onto their first principal directions over ICT's expressions, and each point's
    displacement a linear function of those projections (and, in a model with ``jaw terms``, the
    open-mouth model's, of the jaw's motion within the skull, :func:`jaw_terms`, which the skin alone does
    not tell). A target's vertex takes its model point's map
    (:func:`model_rows`); the handles are the target's closest skin points to the model's; the motion is
    taken within the skull (a stabilised capture's skull stays).

    Why a model: a wrap deformer turns a lash as the lid skin at its root turns, yet ICT's lashes and eye
    meshes move otherwise, and its sockets unlike the skin nearest to them. Posed on the reference's own
    skin, the wrap left the lashes 36 % of their motion off on a blink and guiding the eye sockets by their
    nearest visible skin 122 % (ict_b); the lid model, on the same skin, 2.7 % and 10.8 %.
    """

    def __init__(self, name: str, aligned: np.ndarray, target: Mesh, landmarks: Landmarks, skin: Mesh,
                 parts: list[np.ndarray], hidden: np.ndarray, skin_reach: float):  # fmt: skip
        """``name``: the model's file; ``aligned``: the target's vertices in the source's frame; ``target``
        in its own, where ``landmarks`` lie; ``skin``: the skin the handles lie on (aligned,
        :func:`skin_of`); ``parts``: the parts the model may move (their vertices), ``hidden``: the hidden
        skin it may guide, within ``skin_reach`` of its points. :attr:`vertices`: those it moves, in the
        order of :meth:`pose`'s."""
        model = fitted_model(name)
        self.region = model["region"]
        handles, points = np.asarray(model["handles"]), np.asarray(model["points"])
        size = int(model["basis size"])
        self.jaw_terms = int(model.get("jaw terms", 0))  # after the basis's, in each point's map
        self.basis = handles[:, 3:].reshape(3 * len(handles), size)  # a handle's x, y, z rows in turn
        # aligned offsets = linear @ the target's own offsets (a similarity: exact)
        centre, aligned_centre = target.vertices.mean(0), aligned.mean(0)
        linear = np.linalg.lstsq(target.vertices - centre, aligned - aligned_centre, rcond=None)[0].T
        pieces = [part[piece] for part in parts for piece in sheets(sub_mesh(target, part)[0])]
        self.sides, chosen = [], []
        for side in REGION_SIDES[model["region"]]:
            origin, matrix = region_units(landmarks, model["region"], side)
            units = (target.vertices - origin) @ matrix.T
            row, near = model_rows(pieces, hidden, units, points[:, :4], skin_reach)
            if not len(row):
                continue
            at = handles[:, :3] @ np.linalg.inv(matrix).T + origin  # in the target's frame
            snapped, corners, weights = closest_points(skin, (at - centre) @ linear.T + aligned_centre)
            to_units = matrix @ np.linalg.inv(linear)  # aligned offsets -> the region's units
            terms = size + self.jaw_terms
            # each point's map back in aligned offsets: (point, terms, 3)
            maps = points[row, 4:].reshape(-1, terms, 3) @ np.linalg.inv(to_units).T
            maps = maps.transpose(1, 0, 2).reshape(terms, -1)  # (terms, point x 3): one matrix product
            aligned_origin = (origin - centre) @ linear.T + aligned_centre
            self.sides.append((SurfacePoints(corners, weights), snapped, to_units, maps, aligned_origin))
            chosen.append(near)
        self.vertices = np.concatenate(chosen) if chosen else np.zeros(0, dtype=np.int64)
        self.rest = aligned[self.vertices]

    def pose(self, posed: np.ndarray, skull: np.ndarray, jaw_in_skull: np.ndarray | None = None):
        """(N, K, 3): :attr:`vertices` posed, from the frames' visible skin ``posed`` (N, V, 3), the
        skull's motion (N, 4, 4) and, for a model with jaw terms, the jaw's within the skull (N, 4, 4;
        :func:`jaw_turn`)."""
        still_skull = (skull == np.eye(4)).all()
        relative = jaw_in_skull if self.jaw_terms else None
        moved = []
        for handles, rest, to_units, maps, origin in self.sides:
            at = handles.on(posed)
            if not still_skull:  # the handles' motion within the skull
                inverse = np.linalg.inv(skull)
                at = at @ inverse[:, :3, :3].transpose(0, 2, 1) + inverse[:, None, :3, 3]
            offsets = ((at - rest) @ to_units.T).reshape(len(posed), -1)
            terms = offsets @ self.basis
            if relative is not None:
                terms = np.concatenate([terms, jaw_terms(relative, origin, to_units)], axis=1)
            moved.append((terms @ maps).reshape(len(posed), -1, 3))
        out = self.rest + np.concatenate(moved, axis=1)
        if still_skull:
            return out
        return out @ skull[:, :3, :3].transpose(0, 2, 1) + skull[:, None, :3, 3]


class SkinWrap:
    """Points bound to the skin in the neutral, posed on the deformed skin (a wrap deformer).

    Each point is bound where its *anchor* meets the skin (its closest skin point) and keeps its offset
    from there, turned as the skin around that place turns: the best rotation (weighted Procrustes) of
    the skin vertices within 2 WRAP_RADIUS, Gaussian weights of that width, the triangle's own corners
    always among them. Anchored at a lash's root, a lash's tip turns with its lid instead of sticking to
    whatever skin is nearest to it. One triangle's frame turned a lash as that triangle alone turns, and
    neighbouring lashes, bound to triangles that turn apart, crossed (bench_whole_head, skin-only source
    on a blink: lashes with lashes 1787 crossing triangles against the reference's 1453, the whole head
    8072 against 7786; with the skin around, 1537 and 7655).

    Each patch is taken in its neutral principal frame (its scatter's eigenvectors); per frame, where
    the weighted covariance sends those three directions makes a matrix whose rotation factor is the
    turn (:func:`polar_rotations`). A flat patch says nothing along its normal, so that column also gets
    FLAT_PATCH of the posed patch's normal: it decides a flat patch's turn and changes a curved one's by
    nothing measurable (the lashes' crossings above within two triangles).
    """

    def __init__(self, skin: Mesh, points: np.ndarray, anchors: np.ndarray, radius: float):
        """``skin``: the skin's faces on all of the mesh's vertices (:func:`skin_of`)."""
        import scipy.sparse as sp
        from scipy.spatial import cKDTree

        snapped, corners, weights = closest_points(skin, anchors)
        self.at = SurfacePoints(corners, weights)
        # one turn per distinct binding place (a lash strip's vertices share their roots')
        places, self.place_of = np.unique(snapped, axis=0, return_inverse=True)
        self.place_of = self.place_of.ravel()
        skin_vertices = np.unique(skin.face_vertex_indices)
        around = cKDTree(skin.vertices[skin_vertices]).query_ball_point(places, 2 * radius)
        first = np.unique(self.place_of, return_index=True)[1]
        rows, columns = [], []
        for k, near in enumerate(around):
            chosen = np.union1d(skin_vertices[np.asarray(near, dtype=np.int64)], corners[first[k]])
            rows.append(np.full(len(chosen), k))
            columns.append(chosen)
        rows, columns = np.concatenate(rows), np.concatenate(columns)
        # a triangle larger than the radius (a low-poly head) widens its place's weights to its corners,
        # so that they always count: with weights underflowing to one point, the turn was arbitrary
        to_corners = np.linalg.norm(skin.vertices[corners[first]] - places[:, None], axis=2).max(1)
        width = np.maximum(radius, to_corners)[rows]
        gauss = np.exp(-0.5 * (np.linalg.norm(skin.vertices[columns] - places[rows], axis=1) / width) ** 2)
        gauss /= np.bincount(rows, gauss)[rows]
        self.used, columns = np.unique(columns, return_inverse=True)
        # each patch's principal frame (rows): its weighted scatter's eigenvectors, right-handed
        spread = skin.vertices[self.used][columns]
        spread -= np.stack([np.bincount(rows, gauss * spread[:, a]) for a in range(3)], axis=1)[rows]
        scatter = np.zeros((len(places), 3, 3))
        np.add.at(scatter, rows, gauss[:, None, None] * spread[:, :, None] * spread[:, None, :])
        axes = np.linalg.eigh(scatter)[1][:, :, ::-1].transpose(0, 2, 1)
        axes[:, 2] = np.cross(axes[:, 0], axes[:, 1])
        # the covariance applied to each axis, sum w ((x - c) . axis) q, as rows of one sparse matrix
        along = [gauss * np.einsum("nd,nd->n", spread, axes[rows, k]) for k in range(3)]
        shape = (len(places), len(self.used))
        self.sends = sp.vstack([sp.csr_matrix((a, (rows, columns)), shape=shape) for a in along]).tocsr()
        self.offsets = np.einsum("pkd,pd->pk", axes[self.place_of], points - snapped)  # in those frames

    def turns(self, vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per frame (N, V, 3) and place, the skin's turn there: where it takes the place's three neutral
        axes, each (3, places, N), components first."""
        n, places = len(vertices), self.sends.shape[0] // 3
        flat = np.take(vertices, self.used, axis=1).transpose(1, 0, 2).reshape(len(self.used), 3 * n)
        sent = np.ascontiguousarray((self.sends @ flat).reshape(3, places, n, 3).transpose(0, 3, 1, 2))
        first, second, third = sent  # the covariance's image of each axis, (3, places, N)
        normal = cross(first, second)
        # a patch turned inside out along its normal: the rotation nearest to it keeps the normal's side
        third *= np.where(np.sum(normal * third, axis=0) < 0, -1.0, 1.0)
        size = np.sqrt(np.sqrt((first**2).sum(0) * (second**2).sum(0)))
        third += normal * (FLAT_PATCH * size / np.maximum(np.sqrt((normal**2).sum(0)), 1e-300))
        return polar_rotations(first, second, third)  # each determinant now at least FLAT_PATCH's share

    def pose(self, vertices: np.ndarray) -> np.ndarray:
        """The bound points on the skin of each frame (N, V, 3) -> (N, P, 3)."""
        turned = sum(
            np.take(axis, self.place_of, axis=1) * self.offsets[None, :, k, None]
            for k, axis in enumerate(self.turns(vertices))
        )  # (3, P, N)
        return self.at.on(vertices) + turned.transpose(2, 1, 0)


def partners(
    parts: list[Part], aligned: np.ndarray, source: Mesh, source_parts: list[Part], eye_distance: float
) -> list[tuple[Part, Part]]:
    """(target part, source part) for each following target part with a source part of its role nearby:
    the same name first, else the nearest centre (both in the source's frame)."""
    pairs = []
    for part in (p for p in parts if p.role in FOLLOWING_ROLES):
        centre = aligned[part.vertices].mean(0)
        candidates = [q for q in source_parts if q.role == part.role]
        if not candidates:
            continue
        distance = [float(np.linalg.norm(source.vertices[q.vertices].mean(0) - centre)) for q in candidates]
        order = sorted(range(len(candidates)), key=lambda k: (candidates[k].name != part.name, distance[k]))
        best = order[0]
        if distance[best] <= MATCH_RADIUS * eye_distance:
            pairs.append((part, candidates[best]))
    return pairs


def matched_pieces(part: Mesh, partner: Mesh) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex of ``part``, its closest point on ``partner`` (corners (V, 3), weights (V, 3)), each of
    the part's pieces (its sheets, core.parts) on the partner's piece matched to it: one to one, the
    least mean closest-point distance in all (the Hungarian method). Pieces left without a match, where
    the two have different counts, take the whole partner. Coincident vertices take one partner point."""
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    _, corners, weights = closest_points(partner, part.vertices)
    own, theirs = sheets(part), sheets(partner)
    if len(own) < 2 or len(theirs) < 2:
        return corners, weights
    surfaces = [sub_mesh(partner, vertices)[0] for vertices in theirs]
    # each piece against the MATCH_CANDIDATES pieces of the partner with the nearest centres (stacked cards
    # share theirs), so that a hundred cards against a hundred cost no ten thousand closest-point searches
    centres = np.array([surface.vertices.mean(0) for surface in surfaces])
    k = min(MATCH_CANDIDATES, len(theirs))
    candidates = cKDTree(centres).query([part.vertices[piece].mean(0) for piece in own], k=k)[1]
    cost = np.full((len(own), len(theirs)), 1e30)  # never chosen where another assignment exists
    found = {}  # (i, j): piece i's closest points on piece j (points, corners, weights)
    for i, piece in enumerate(own):
        for j in np.atleast_1d(candidates[i]):
            found[i, j] = closest_points(surfaces[j], part.vertices[piece])
            cost[i, j] = np.linalg.norm(found[i, j][0] - part.vertices[piece], axis=1).mean()
    for i, j in zip(*linear_sum_assignment(cost), strict=True):
        if (i, j) not in found:
            continue  # no candidate left for it: the whole partner, as above
        corners[own[i]] = theirs[j][found[i, j][1]]
        weights[own[i]] = found[i, j][2]
    shared = weld_map(part)  # coincident vertices of two sheets (a strip's shared roots) keep together
    return corners[shared], weights[shared]


def fitted_onto(part: Mesh, partner: Mesh, bending: bool) -> Mesh:
    """``part`` moved onto ``partner`` for a closest-point match: by ICP (a similarity, FIT_ROUNDS rounds
    of closest points), then, where ``bending``, by a non-rigid ICP whose steps are smoothed over the part
    (its step solves (I + s L) d = closest - x, L the graph Laplacian, for each stiffness s of
    BENDING_STIFFNESS in turn, BENDING_ROUNDS each).

    Why the bending: ICT's jaw open moves the front of its gums and tongue with the jaw and keeps the back
    still, with a step between neighbouring vertices; a target vertex beside it whose closest point fell
    on the other side moved up to 1.87 cm where the reference keeps it still (bench_whole_head, head_e, a
    source with parts). The similarity alone: 0.38 cm; with the bending: 0.17 (and 0.30 -> 0.08, 0.72 ->
    0.09 cm on head_b and head_g). A lash card is not bent: a closest-point step would fold it."""
    closest = ClosestPoints(partner)
    for _ in range(FIT_ROUNDS):
        fit = similarity_transform(part.vertices, closest(part.vertices)[0], scale=True)
        part = part.with_vertices(part.vertices @ fit[:3, :3].T + fit[:3, 3])
    if not bending:
        return part
    return part.with_vertices(bent_onto(part, closest, np.ones(part.n_vertices)))


def bent_onto(mesh: Mesh, closest: ClosestPoints, trust: np.ndarray, held=None) -> np.ndarray:
    """``mesh``'s vertices moved onto the surface of ``closest`` by a non-rigid ICP whose steps are
    smoothed over the mesh: each step solves (W + s L) d = W (goal - x), L the graph Laplacian, W the
    per-vertex ``trust``, for each stiffness s of BENDING_STIFFNESS in turn, BENDING_ROUNDS each. A
    vertex's goal is its closest point there, but for the vertices ``held`` (rows, points), held to those
    points."""
    import scipy.sparse as sp

    vertices = mesh.vertices.copy()
    laplacian = Tents.of(mesh).graph_laplacian()
    free = np.arange(mesh.n_vertices) if held is None else np.setdiff1d(np.arange(mesh.n_vertices), held[0])
    goal = vertices.copy()
    if held is not None:
        goal[held[0]] = held[1]
    for stiffness in BENDING_STIFFNESS:
        system = (sp.diags(trust) + stiffness * laplacian).tocsc()
        solve = factorize_spd(system, solves=BENDING_ROUNDS)
        for _ in range(BENDING_ROUNDS):
            goal[free] = closest(vertices[free])[0]
            vertices = vertices + solve(trust[:, None] * (goal - vertices))
    return vertices


class FollowedParts:
    """Target parts that take the displacement of their source partner's surface (see the module doc).

    Each vertex's partner point is its closest point on the partner, once the part is fitted onto its
    partner (:func:`fitted_onto`): the global alignment leaves two people's lashes apart by more than a
    strand's width, and their gums by 0.2-0.5 cm, and a closest point would then pair the wrong places
    (measured: lashes on a blink 11.6 % of their motion off without the fit, 8.7 % with it). A part made
    of several pieces (ICT's lashes: six cards per
    strip, stacked 0.01-0.03 cm apart) takes its closest points piece by piece, on the partner's piece
    matched to it (:func:`matched_pieces`): by closest point alone, 54 % of the lash vertices found
    their partner on another card than their own, and the cards, moving as other cards do, crossed each
    other (bench_whole_head: lashes with lashes on a blink 1641 crossing triangles against the
    reference's 1453; 1446 matched piece by piece).
    """

    def __init__(self, aligned: Mesh, source: Mesh, pairs: list[tuple[Part, Part]]):
        """``aligned``: the target mesh in the source's frame."""
        self.vertices = np.concatenate([part.vertices for part, _ in pairs])
        corners, weights = [], []
        for part, partner in pairs:
            surface = sub_mesh(source, partner.vertices)[0]
            alone = sub_mesh(aligned, part.vertices)[0]
            alone = fitted_onto(alone, surface, bending=part.role != "attached")
            c, w = matched_pieces(alone, surface)
            corners.append(partner.vertices[c])  # back to the source's own vertex numbers
            weights.append(w)
        self.partner = SurfacePoints(np.concatenate(corners), np.concatenate(weights))
        # where the followed vertices lie, less where their partner points lie, in the neutral
        self.offset = aligned.vertices[self.vertices] - self.partner.on(source.vertices[None])[0]

    def pose(self, source_frames: np.ndarray) -> np.ndarray:
        """(N, P, 3): the followed vertices, moved as their source points move."""
        return self.offset + self.partner.on(source_frames)


class RootCorrection:
    """Followed parts that touch the skin in the neutral keep touching it.

    A part's *roots* are its vertices on the skin. Each frame, what a root misses
    of the skin (its closest skin point in the neutral, carried by the skin) is
    added to the part's vertices nearest to it, fading to nothing over FALLOFF:
    the root stays on the lid, the tip keeps the source's motion. Roots are looked
    up within each part, so that coincident roots of two parts (a lash and the
    lacrimal fluid on one lid vertex) both land on the skin.
    """

    def __init__(self, skin: Mesh, touching_skin, followed_parts: list[np.ndarray], eye_distance):
        """``skin``: the skin's faces on all of the mesh's vertices (:func:`skin_of`)."""
        from scipy.spatial import cKDTree

        points = skin.vertices
        rows, nearest_roots, falloff, first = [], [], [], 0  # rows: positions in the followed vertices
        for vertices in followed_parts:
            roots = np.flatnonzero(touching_skin[vertices])
            if len(roots):
                reach, nearest = cKDTree(points[vertices[roots]]).query(points[vertices])
                rows.append(first + np.arange(len(vertices)))
                nearest_roots.append(first + roots[nearest])
                falloff.append(np.clip(1 - reach / (FALLOFF * eye_distance), 0.0, 1.0))
            first += len(vertices)
        followed = np.concatenate(followed_parts)
        self.rows = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        nearest_roots = np.concatenate(nearest_roots) if rows else np.zeros(0, dtype=np.int64)
        self.root_rows, self.root_of_row = np.unique(nearest_roots, return_inverse=True)
        self.falloff = np.concatenate(falloff)[None, :, None] if rows else np.zeros((1, 0, 1))
        self.on_skin = None  # the roots' places on the skin, and their offsets from there (within TOUCHING)
        if len(self.root_rows):
            at_roots = points[followed[self.root_rows]]
            snapped, corners, weights = closest_points(skin, at_roots)
            self.on_skin, self.offsets = SurfacePoints(corners, weights), at_roots - snapped

    def correct(self, followed: np.ndarray, posed: np.ndarray) -> None:
        """Shift the followed vertices (N, P, 3) in place onto the skin of ``posed`` (N, V, 3)."""
        if self.on_skin is None:
            return
        miss = self.on_skin.on(posed) + self.offsets - followed[:, self.root_rows]
        followed[:, self.rows] += self.falloff * miss[:, self.root_of_row]


@dataclass
class SkinFit:
    """The target's skin with its visible vertices' partners on the source, which place the hidden skin's
    partners (:func:`hidden_partner_points`)."""

    skin: Mesh  # the target's skin alone, in the source's frame
    vertices: np.ndarray  # its vertices' numbers in the target
    partners: np.ndarray  # per skin vertex, its partner point on the source (the correspondence's)


def hidden_partner_points(
    fit: SkinFit, hidden: np.ndarray, onto: ClosestPoints, follow: np.ndarray
) -> np.ndarray:
    """(H, 3): where the hidden vertices ``hidden`` lie once the target's skin is bent onto the source's
    (:func:`bent_onto`), its visible vertices held to their partners and its hidden ones drawn to their
    closest points on ``onto``, the source's own hidden skin, by HIDDEN_FIT_TRUST times ``follow``, how
    near that is to each.

    Why: the closest point of a hidden vertex as it lies is another place of the source's skin wherever
    the two skins differ there. head_g's eye socket row behind the eyeball's equator lies 0.34 cm higher
    than the source's same row, and ICT's blink moves the source's socket with a step across one edge; the
    closest point fell on the moving row, so the row moved 0.23 cm on a blink where the reference keeps it
    still. Under head_g's chin, 0.4 cm in front of the source's, the closest points lay nearer the chin and
    moved 2.67 cm where the source's same vertices move 2.42. Held at the visible skin, whose partners the
    correspondence gives, the fitted skin carries those partners inwards (HIDDEN_FIT_TRUST has the
    figures)."""
    rows = positions_in(hidden, fit.vertices)
    visible = np.setdiff1d(np.arange(len(fit.vertices)), rows)
    trust = np.full(len(fit.vertices), 1.0)
    trust[rows] = np.maximum(HIDDEN_FIT_TRUST * follow, GUIDE_FLOOR)
    return bent_onto(fit.skin, onto, trust, (visible, fit.partners[visible]))[rows]


class HiddenSkin:
    """The target's skin that the cylinder cannot see, moved by a guide instead of VTC's guess (module doc).

    ``hidden``: those target vertices; ``visible``: the rest of its skin; ``source_hidden``: the source's
    own hidden skin (may be empty); ``skull_weight``: per hidden vertex, 1 above the bite, 0 below it;
    ``bones``: the target's parts that move rigidly with the skull or the jaw (teeth, eyeballs, gums and
    tongue), whose motion guides only the hidden skin within BONE_REACH of them; ``edges``: the target
    mesh's edges (core.vtc.Tents ``tail``, ``head``); ``throat``: per hidden vertex, how far it lies
    behind the throat depth (:func:`throat_shares`; None: no teeth); ``sides``: per target and per source
    vertex, the lip it lies on (core.parts.lip_sides; None: no lips told apart), so that an inner lip
    follows its own lip's hidden skin (core.parts.on_other_lip): they touch in the neutral; ``skin_fit``:
    what places each hidden vertex's partner on the source's hidden skin (:func:`hidden_partner_points`;
    None: its closest point there).

    The hidden skin's displacement is the smoothest one (uniform graph Laplacian) that starts from the
    visible skin's around it and keeps to its guide as firmly as the guide is trusted: one sparse system,
    factored once, every frame a right-hand side. A guide blended in vertex by vertex instead creased the
    skin where guided and unguided vertices met (a ragged fold under the chin on a jaw open). The source's
    own hidden skin is a close guide, kept to FOLLOW_STIFFNESS times more firmly inwards from the visible
    skin, wholly where deepest (an eye socket between the lid and the eyeball); a bone is a rough one (the
    skin does not move with it as one piece), kept to BONE_STIFFNESS as it fades in, but THROAT_STIFFNESS
    behind the throat depth, where ICT's jaw open keeps everything still: held as softly as in front, the
    back wall of a skin-only source's mouth socket, which the reference keeps still, moved 0.17 cm with
    the jaw-side skin around it (ict_b; 0.06 now, bench_whole_head's eight heads 0.19 -> 0.13 cm at the
    median head, the socket 36.1 % -> 35.0 % of its motion off). bench_whole_head on
    two heads, against the blend: skin-only source, spikes on a jaw open 289 and 300 -> 209 and 194,
    flipped faces on a smile 372 and 310 -> 348 and 280, the mouth socket 48 % and 46 % -> 40 % and 41 %
    of its motion off; a source with parts, spikes 85 and 117 -> 71 and 77; the face region's worst
    vertex on a jaw open 0.80 and 1.00 -> 0.72 and 0.80 cm with either source.
    """

    def __init__(
        self, aligned, hidden, visible, source: Mesh, source_hidden, skull_weight, bones, edges,
        eye_distance: float, modelled: np.ndarray | None = None, yielding: np.ndarray | None = None,
        throat: np.ndarray | None = None, sides: tuple[np.ndarray, np.ndarray] | None = None,
        skin_fit: SkinFit | None = None,
    ):  # fmt: skip
        import scipy.sparse as sp
        from scipy.spatial import cKDTree

        self.vertices, self.rest = hidden, aligned[hidden]
        self.skull_weight = skull_weight[None, :, None]
        from_visible = cKDTree(aligned[visible]).query(self.rest)[0]
        fade = np.clip(from_visible / (HIDDEN_FADE * eye_distance), 0.0, 1.0)
        # The skull's and the jaw's motion is the motion of skin lying on them: the mouth socket around
        # the teeth, the eye sockets around the eyeballs. Skin hidden far from every bone (the underside
        # of the chin, the base of the neck behind the collar) keeps VTC's guess from the visible skin
        # around it: taking the jaw's motion there, 14 cm below the hinge, it flew 6-7 cm on a jaw open.
        on_bone = np.ones(len(hidden))
        if len(bones):
            reach = cKDTree(aligned[bones]).query(self.rest)[0] / (BONE_REACH * eye_distance)
            on_bone = np.clip(2.0 - reach, 0.0, 1.0)
        follow = np.zeros(len(hidden))
        self.partner = None  # the partner points on the source's own hidden skin
        surface = sub_mesh(source, source_hidden)[0]
        if surface.n_faces:
            closest = ClosestPoints(surface)  # one ray-casting scene for the queries and the fit
            snapped, corners, weights = closest(self.rest)
            reach = np.linalg.norm(snapped - self.rest, axis=1) / (HIDDEN_MATCH * eye_distance)
            follow = np.clip(1.5 - reach, 0.0, 1.0)  # how near the source's own hidden skin is
            if skin_fit is not None:  # placed by the visible skin's correspondence
                snapped, corners, weights = closest(hidden_partner_points(skin_fit, hidden, closest, follow))
            if sides is not None:  # the inner lips touch in the neutral: each follows its own lip
                # (a partner on the other lip rebinds from where the vertex lies, not from where the fit
                # put it: from there, a skin-only source's inner lips crossed more, six heads in-process,
                # flipped faces over all frames 2,297 -> 2,340)
                on_other_lip(self.rest, surface, (sides[0][hidden], sides[1][source_hidden]), snapped,
                             corners, weights)  # fmt: skip
            self.partner = SurfacePoints(source_hidden[corners], weights)
            self.offset = self.rest - snapped
        # Where the source's own hidden skin is not wholly near, a region model (SkinModel) guides the
        # sockets, as closely: a skin-only source's nearest hidden skin (inside its lids) lies 0.5-1.4 cm
        # from its eye sockets. On a blink onto ict_b (skin-only source), the eye sockets were 112 % of
        # their motion off guided by it, 39 % by the lid model blended with it as it fades, 25 % by the
        # lid model alone.
        self.model_rows = self.model_columns = None
        if modelled is not None:
            rows = np.flatnonzero(np.isin(hidden, modelled) & (follow < 1))
            if len(rows):
                self.model_rows = rows
                self.model_columns = positions_in(hidden[rows], modelled)
                # a yielding model's guide gives way to the source's own hidden skin as that nears
                yields = np.zeros(len(rows), dtype=bool) if yielding is None else yielding[self.model_columns]
                self.model_keep = np.where(yields, follow[rows], 0.0)[None, :, None]
                follow = follow.copy()
                follow[rows] = 1.0
        # the guide: the source's own hidden skin where near, else the bones; trusted as much as either
        deep = fade / np.maximum(1.0 - fade, 1e-3)  # firmer inwards: fully the guide where deepest
        bone = BONE_STIFFNESS + (THROAT_STIFFNESS - BONE_STIFFNESS) * (0.0 if throat is None else throat)
        firm = FOLLOW_STIFFNESS * deep * follow + bone * fade * (1.0 - follow) * on_bone
        self.pull = firm[:, None]
        trust = follow + (1.0 - follow) * on_bone
        self.guide_rigid = np.where(trust > 0, (1.0 - follow) * on_bone / np.maximum(trust, 1e-300), 0.0)
        n = len(aligned)
        adjacency = sp.csr_matrix((np.ones(len(edges[0])), edges), shape=(n, n))
        adjacency = ((adjacency + adjacency.T) > 0).astype(np.float64).tocsr()
        inner = adjacency[hidden]
        self.around = np.setdiff1d(inner.indices, hidden)  # the visible vertices next to hidden ones
        self.coupling = inner[:, self.around].tocsr()
        self.aligned_around = aligned[self.around]
        degree = np.asarray(inner.sum(1)).ravel()
        system = sp.diags(degree + firm + GUIDE_FLOOR) - inner[:, hidden]  # the floor: VTC's guess, barely
        self._solve = factorize_spd(system.tocsc())

    def pose(self, posed: np.ndarray, guessed: np.ndarray, skull, jaw, source_frames: np.ndarray,
             modelled: np.ndarray | None = None, yielding: np.ndarray | None = None):  # fmt: skip
        """(N, H, 3): the hidden vertices, from the frames' skin so far ``posed`` (N, V, 3; the visible skin
        VTC's), VTC's guess ``guessed`` (N, H, 3), the rigid motions, the region models' vertices
        (:class:`SkinModel`, N x ``modelled`` x 3; None without them) and per frame how far the yielding
        models' guides give way (N,; None: wholly)."""
        # blends as a + w (b - a): fewer passes over (N, H, 3) than w b + (1 - w) a
        with_jaw = transform_points(jaw, self.rest)
        rigid = with_jaw + self.skull_weight * (transform_points(skull, self.rest) - with_jaw)
        guide = rigid
        if self.partner is not None:
            followed = self.offset + self.partner.on(source_frames)
            guide = followed + self.guide_rigid[None, :, None] * (rigid - followed)
        if self.model_rows is not None:
            taken = modelled[:, self.model_columns]
            keep = self.model_keep if yielding is None else self.model_keep * yielding[:, None, None]
            guide[:, self.model_rows] = taken + keep * (guide[:, self.model_rows] - taken)
        n = len(posed)
        shift = (guide - self.rest) * self.pull + GUIDE_FLOOR * (guessed - self.rest)
        around = np.take(posed, self.around, axis=1) - self.aligned_around
        rhs = shift.transpose(1, 0, 2).reshape(len(self.rest), 3 * n)
        rhs += self.coupling @ around.transpose(1, 0, 2).reshape(len(self.around), 3 * n)
        return self.rest + self._solve(rhs).reshape(-1, n, 3).transpose(1, 0, 2)


def faces_around(triangles: np.ndarray, n_vertices: int):
    """The triangles around each vertex: a V x F sparse incidence matrix (CSR)."""
    import scipy.sparse as sp

    rows, faces = triangles.ravel(), np.repeat(np.arange(len(triangles)), 3)
    return sp.csr_matrix((np.ones(len(rows), dtype=bool), (rows, faces)), shape=(n_vertices, len(triangles)))


def carry_pushes_over_turned_faces(out, before, pushed, triangles, rest_normals, faces_of) -> None:
    """Where the collision pass's pushes (``pushed`` (N, V) of ``out``, from ``before``) turned a face
    over against the neutral's (``rest_normals``), move its corners that were not pushed by its pushed
    corners' mean push, in place (then their faces in turn, up to CONTACT_ROUNDS rings). ``faces_of``:
    the triangles around each vertex (:func:`faces_around`).

    Why: a lid's margin is a strip of triangles 0.002-0.004 cm^2 between the lid and the eyeball, and
    pushing the vertices on the eyeball's side out of a turning eyeball, each along its normal, turned
    the strip over: on a look to the left 17 faces of ICT's head_c flipped (2 without the pass; the
    reference: none). Undoing those pushes instead left the lids in the eyeballs: the head crossed
    itself on 7,849 triangles on a blink against the reference's 7,786. Only the faces around the pushed
    vertices are looked at, then those around the corners carried along: over all faces, each frame, it
    cost 1.4 ms of a whole head's 7 ms pose (ICT's head_b, 24 frames); so, 0.6 ms."""
    n_faces = len(triangles)
    frame, vertex = np.nonzero(pushed)  # where to look: then the corners carried along
    for _ in range(CONTACT_ROUNDS):
        if len(frame) == 0:
            return
        row, face = faces_of[vertex].nonzero()  # each pushed vertex's faces, in its frame
        keys = np.unique(frame[row] * n_faces + face)
        frame, face = keys // n_faces, keys % n_faces
        corners = triangles[face]
        now, was = out[frame[:, None], corners], before[frame[:, None], corners]
        side_now = np.einsum("fd,fd->f", np.cross(now[:, 1] - now[:, 0], now[:, 2] - now[:, 0]),
                             rest_normals[face])  # fmt: skip
        side_was = np.einsum("fd,fd->f", np.cross(was[:, 1] - was[:, 0], was[:, 2] - was[:, 0]),
                             rest_normals[face])  # fmt: skip
        turned = np.flatnonzero((side_now < 0) & (side_was >= 0))
        if len(turned) == 0:
            return
        frame, corners = frame[turned], corners[turned]
        by = pushed[frame[:, None], corners]  # (T, 3): which corners were pushed
        push = ((now[turned] - was[turned]) * by[:, :, None]).sum(1) / by.sum(1, keepdims=True)
        rows, columns = np.nonzero(~by)
        places, where = np.unique(frame[rows] * out.shape[1] + corners[rows, columns], return_inverse=True)
        count = np.bincount(where)
        mean = np.stack([np.bincount(where, push[rows, d]) for d in range(3)], axis=1) / count[:, None]
        frame, vertex = places // out.shape[1], places % out.shape[1]
        out[frame, vertex] = before[frame, vertex] + mean
        pushed[frame, vertex] = True


def contacts(target: Mesh, aligned: np.ndarray, parts: list[Part], axes: FaceAxes, eye_distance: float):
    """The collision pass (core.contacts): the closed rigid parts (eyeballs, teeth) in obstacles by what
    moves them (the skull, the jaw, an eye's turn), each with the skin, gums and attached parts that must
    stay out of it. Vertices of two parts that touch lie in one place: pushed alike, they keep touching."""
    surface = target.with_vertices(aligned)
    by_motion: dict = {}  # what moves them: the closed rigid parts
    for part in parts:
        if part.role not in ("upper_teeth", "lower_teeth", "eyeball"):
            continue
        alone = sub_mesh(surface, part.vertices)[0]
        if is_closed(alone):
            side = int(np.sign(axes.local(target.vertices[part.vertices]).mean(0)[0]))
            moved_by = {"upper_teeth": "skull", "lower_teeth": "jaw", "eyeball": side}[part.role]
            by_motion.setdefault(moved_by, []).append((part.vertices, alone))
    movers = role_vertices(parts, "skin", "gums", "attached")
    obstacles = []
    for moved_by, closed in by_motion.items():
        pieces = [vertices for vertices, _ in closed]
        for group in apart_groups([alone for _, alone in closed]):
            together = sub_mesh(surface, np.sort(np.concatenate([pieces[k] for k in group])))[0]
            obstacles.append((RigidObstacle(together, aligned, movers, eye_distance), moved_by))
    return obstacles


class Coincident:
    """Vertices that lie in one place in the neutral, of one part or of two, move as one point.

    Each part moves by its own rule, so two parts touching at a vertex (a lash's root on the lacrimal
    fluid, the eye occlusion's rim on the lid) part wherever their rules differ: on a remeshed skin no
    lash root lies on a skin vertex, the roots are not corrected, and coincident pairs opened 0.067 cm
    on a blink (bench_whole_head, population). Each group of coincident vertices takes the position of
    its leaders: a rigid part's vertices where it has them (they must stay rigid), else the skin's (what
    is seen), else the mean of all. Each member keeps its neutral offset from its leaders (below
    TOUCHING of the head's size), so that the neutral maps onto itself exactly: joined onto their
    leaders' point, 115 lash and eye-mesh vertices of bench_whole_head's head_g left the rest frame by
    up to 2.6e-5 cm, and that alone turned 99 more triangles into crossing ones (touching parts).
    """

    LEAD = {"eyeball": 0, "upper_teeth": 0, "lower_teeth": 0, "skin": 1}  # lower leads; the rest: 2

    def __init__(self, aligned: np.ndarray, parts: list[Part]):
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        size = float(np.linalg.norm(np.ptp(aligned, axis=0)))
        pairs = cKDTree(aligned).query_pairs(TOUCHING * size, output_type="ndarray")
        self.members = np.unique(pairs)
        self.joining = None
        if len(self.members) == 0:
            return
        rank = np.full(len(aligned), 2)
        for part in parts:
            rank[part.vertices] = self.LEAD.get(part.role, 2)
        local = np.searchsorted(self.members, pairs)
        n = len(self.members)
        graph = sp.coo_matrix((np.ones(len(local)), (local[:, 0], local[:, 1])), shape=(n, n))
        _, group = connected_components(graph, directed=False)
        member_rank = rank[self.members]
        best = np.full(group.max() + 1, 2)
        np.minimum.at(best, group, member_rank)
        leads = member_rank == best[group]
        in_group = sp.csr_matrix((np.ones(n), (np.arange(n), group)), shape=(n, len(best)))
        leading = sp.diags(leads.astype(float)) @ in_group
        joining = (in_group @ leading.T).tocsr()  # each member's row: its group's leaders
        self.joining = sp.diags(1.0 / np.asarray(joining.sum(1)).ravel()) @ joining
        self.offsets = aligned[self.members] - self.joining @ aligned[self.members]  # (members, 3)

    def join(self, out: np.ndarray) -> None:
        """Put each group of ``out`` (N, V, 3) where its leaders are, in place."""
        if self.joining is None:
            return
        n = len(out)
        flat = np.take(out, self.members, axis=1).transpose(1, 0, 2).reshape(len(self.members), 3 * n)
        out[:, self.members] = (self.joining @ flat).reshape(-1, n, 3).transpose(1, 0, 2) + self.offsets


class PartMotion:
    """Moves every part of the target by its role, given the skin's VTC result and the source frames."""

    def __init__(
        self,
        target: Mesh,
        aligned: np.ndarray,
        parts: list[Part],
        target_axes: FaceAxes,
        bite: float,
        source: Mesh,
        source_parts: list[Part],
        source_landmarks: Landmarks,
        frame: CylinderFrame | None = None,
        elsewhere: np.ndarray | None = None,
        target_landmarks: Landmarks | None = None,
        skin_binding=None,
        sides: tuple[np.ndarray, np.ndarray] | None = None,
        skin_partners: np.ndarray | None = None,
    ):
        """``aligned``: the target neutral's vertices in the source's frame; ``target_axes`` and
        ``bite`` in the target's own frame (core.parts); ``source_parts``: [] for a skin-only source;
        ``frame``: the cylinder of the paper's correspondence, whose hidden skin :class:`HiddenSkin`
        moves (None where every vertex has a partner: the refined correspondence); ``elsewhere``: per
        skin vertex, whether the correspondence gives it no partner on the source's skin though the
        cylinder sees it (stages.retarget.unpartnered): moved as the hidden skin is; ``target_landmarks``: the
        target's, in its own frame, which place the region models (:class:`SkinModel`; None: none);
        ``skin_binding``: the skin's binding to the resampled target where stages.retarget made one, kept for
        the skin's Retargeter so that the skin is bound once for both; ``sides``: the target's inner lips
        (core.parts.lip_sides within INNER_LIP_REACH) and the source's lips, which the hidden skin's guide
        keeps apart as the binding keeps the lips; ``skin_partners``: per skin vertex, its partner point
        on the source through the correspondence (stages.retarget.SkinBinding.points_on), which places
        the hidden skin's partners (:func:`hidden_partner_points`; None: their closest points)."""
        self.source_neutral = source_neutral = source.vertices
        self.aligned = aligned
        self.skin = role_vertices(parts, "skin")
        source_axes = FaceAxes.of(source_landmarks)
        # The skull and the jaw: the source's own teeth where it has them. Without them, the skull
        # stays (a face capture is stabilised: ICT's smile moves every vertex of its face, so no skin
        # is still enough to fit a head motion to), and the jaw follows the source's chin.
        self.skull = RigidRegion(role_vertices(source_parts, "upper_teeth"))
        self.jaw = RigidRegion(role_vertices(source_parts, "lower_teeth"))
        source_skin = role_vertices(source_parts, "skin") if source_parts else np.arange(len(source_neutral))
        if len(self.jaw.vertices) < 3:  # the skin's slide over the jaw, modelled
            self.jaw = JawFromSkin(source_neutral, source_skin, source_landmarks, source_axes)
        self.hinge_axis = source_axes.axes[0]  # the jaw opens about the face's right axis
        self.with_skull = role_vertices(parts, "eyeball", "upper_teeth")
        self.with_jaw = role_vertices(parts, "lower_teeth", "tongue")
        self.gums = role_vertices(parts, "gums")

        teeth = role_vertices(parts, "upper_teeth", "lower_teeth")
        teeth_back = target_axes.local(target.vertices[teeth])[:, 2].min() if len(teeth) else None

        def skull_weight(vertices):  # 1: with the skull, 0: with the jaw
            return skull_shares(target_axes.local(target.vertices[vertices]), bite, teeth_back)

        def throat_weight(vertices):  # 1: behind the throat depth, where the skull holds all still
            if teeth_back is None:
                return None
            return throat_shares(target_axes.local(target.vertices[vertices]), teeth_back)

        if len(teeth) and len(self.gums):
            local = target_axes.local(target.vertices[self.gums])
            self.gum_weight = gum_skull_shares(local, target_axes.local(target.vertices[teeth]), bite)
        else:
            self.gum_weight = skull_weight(self.gums)
        self.eyes = []  # (side, target eyeball, source eyeball) per side where both have one: gaze
        for side in (-1, 1):
            target_eye = eyeball_of_side(parts, target_axes, target.vertices, side)
            source_eye = eyeball_of_side(source_parts, source_axes, source_neutral, side)
            if len(target_eye) and len(source_eye) >= 3:
                self.eyes.append((side, target_eye, RigidRegion(source_eye)))
        pairs = partners(parts, aligned, source, source_parts, source_axes.eye_distance)
        self.followed = FollowedParts(target.with_vertices(aligned), source, pairs) if pairs else None
        partnered = {id(part) for part, _ in pairs}
        wrapped = [p.vertices for p in parts if p.role == "attached" and id(p) not in partnered]
        skin_faces = np.flatnonzero(np.isin(target.face_vertex_indices[target.face_starts], self.skin))
        surface = target.with_vertices(aligned)
        skin_surface = skin_of(surface, skin_faces)  # what wrapped parts and roots bind to
        touching_skin = on_skin(aligned, self.skin)
        self.skin_hidden = None  # which skin vertices the cylinder cannot see (the skin's solve uses it too)
        self.skin_binding = skin_binding
        hidden = np.zeros(0, dtype=np.int64)
        if frame is not None:
            self.skin_hidden = hidden_vertices(sub_mesh(surface, self.skin)[0], frame)
            if elsewhere is not None:
                self.skin_hidden |= elsewhere
            hidden = self.skin[self.skin_hidden]
        # the lids' parts without a partner, the eye sockets and the mouth socket by the region models
        # (SkinModel), read off the visible skin
        self.skin_models: list[SkinModel] = []
        self.modelled = np.zeros(0, dtype=np.int64)  # their vertices, in the order of their poses
        yielding = np.zeros(0, dtype=bool)  # per modelled vertex: the mouth models' (HiddenSkin)
        self.mouth_open = None  # (the open-mouth model, its vertices' columns among the modelled)
        lid_parts: list[np.ndarray] = []  # per wrapped part, its vertices the lid model moves
        if target_landmarks is not None and (wrapped or len(hidden)):
            seen = skin_of(surface, skin_faces[~faces_touching(target, hidden)[skin_faces]])
            for name, model_parts, reach in (("lid_model.json", wrapped, LID_SKIN_REACH),
                                             ("mouth_model.json", [], MOUTH_SKIN_REACH)):  # fmt: skip
                free = np.setdiff1d(hidden, self.modelled)
                model = SkinModel(name, aligned, target, target_landmarks, seen, model_parts, free, reach)
                if len(model.vertices):
                    self.skin_models.append(model)
                    columns = np.arange(len(self.modelled), len(self.modelled) + len(model.vertices))
                    self.modelled = np.concatenate([self.modelled, model.vertices])
                    yielding = np.r_[yielding, np.full(len(model.vertices), model.region == "mouth")]
                    if model.region == "mouth":  # its points are the mouth model's, so are its vertices
                        opened = SkinModel("mouth_open_model.json", aligned, target, target_landmarks, seen,
                                           model_parts, free, reach)  # fmt: skip
                        assert (opened.vertices == model.vertices).all()
                        self.mouth_open = (opened, columns)
            lid_parts = [v[np.isin(v, self.modelled)] for v in wrapped]
            lid_parts = [v for v in lid_parts if len(v)]
        self.attached = np.sort(np.concatenate(wrapped)) if wrapped else np.zeros(0, dtype=np.int64)
        self.wrap = None
        if len(self.attached):
            anchors = attachment_anchors(aligned, touching_skin, wrapped)
            radius = WRAP_RADIUS * source_axes.eye_distance
            self.wrap = SkinWrap(skin_surface, aligned[self.attached], anchors, radius)
        self.lid_attached = None  # (vertices, their columns in the lid model's, the model's share)
        if lid_parts:
            vertices = np.concatenate(lid_parts)
            columns = positions_in(vertices, self.modelled)
            ramp = lid_ramps(aligned, touching_skin, lid_parts, LID_RAMP * source_axes.eye_distance)
            self.lid_attached = (vertices, columns, ramp[None, :, None])
        self.hidden_skin = None
        if len(hidden):
            source_hidden = source_skin[hidden_vertices(sub_mesh(source, source_skin)[0], frame)]
            visible = np.setdiff1d(self.skin, hidden)
            skin_fit = None
            if skin_partners is not None:
                skin_fit = SkinFit(sub_mesh(surface, self.skin)[0], self.skin, skin_partners)
            bones = np.concatenate([self.with_skull, self.with_jaw, self.gums])
            tents = Tents.of(target)
            edges = tents.tail, tents.head
            self.hidden_skin = HiddenSkin(aligned, hidden, visible, source, source_hidden,
                                          skull_weight(hidden), bones, edges,
                                          source_axes.eye_distance, self.modelled, yielding,
                                          throat_weight(hidden), sides, skin_fit)  # fmt: skip
        self.roots = None  # followed parts touching the skin keep touching it
        if self.followed is not None:
            followed_parts = [part.vertices for part, _ in pairs]
            eye_distance = source_axes.eye_distance
            self.roots = RootCorrection(skin_surface, touching_skin, followed_parts, eye_distance)
        self.coincident = Coincident(aligned, parts)
        self.contacts = contacts(target, aligned, parts, target_axes, source_axes.eye_distance)
        # what the collision pass's carry looks at (carry_pushes_over_turned_faces)
        self.triangles = target.triangles()
        corners = aligned[self.triangles]
        self.rest_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        self.faces_of = faces_around(self.triangles, len(aligned))

    def pose(self, skin_result: np.ndarray, source_frames: np.ndarray, jaw: np.ndarray | None = None):
        """Full target vertices (N, V, 3), in the source's frame, from the skin's result (N, skin, 3).

        ``jaw`` (N, 4, 4): the source's jaw motion where the capture gives it (its ``jaw.json``), taken as
        it is; else the source's lower teeth's, or its skin's through the jaw model."""
        out = np.repeat(self.aligned[None], len(skin_result), axis=0)
        out[:, fast_index(self.skin)] = skin_result
        skull = self.skull.motions(self.source_neutral, source_frames)
        if jaw is None:
            jaw = self.jaw.motions(self.source_neutral, source_frames)
            jaw = without_closing(skull, jaw, self.hinge_axis)
        jaw_in_skull, jaw_turns = jaw_turn(skull, jaw)
        modelled = None  # off the visible skin: first
        if self.skin_models:
            modelled = [model.pose(out, skull, jaw_in_skull) for model in self.skin_models]
            modelled = np.concatenate(modelled, axis=1)
        if self.hidden_skin is not None:
            hidden = self.hidden_skin.vertices
            guessed = np.take(out, hidden, axis=1)
            yielding = None
            if self.mouth_open is not None:  # the mouth models by the opening (MOUTH_MODEL_OPENING)
                opened, columns = self.mouth_open
                share = mouth_model_share(np.degrees(jaw_turns @ self.hinge_axis))
                opening = share < 1.0  # only these frames take any of the open-mouth model
                if opening.any():
                    posed_open = opened.pose(out[opening], skull[opening], jaw_in_skull[opening])
                    closed = modelled[opening][:, columns]
                    blended = posed_open + share[opening, None, None] * (closed - posed_open)
                    modelled[np.ix_(opening, columns)] = blended
                yielding = 1.0 - (1.0 - MOUTH_MODEL_YIELD) * share
            posed_hidden = self.hidden_skin.pose(out, guessed, skull, jaw, source_frames, modelled, yielding)
            out[:, hidden] = posed_hidden
        with_skull, with_jaw = fast_index(self.with_skull), fast_index(self.with_jaw)
        out[:, with_skull] = transform_points(skull, self.aligned[with_skull])
        out[:, with_jaw] = transform_points(jaw, self.aligned[with_jaw])
        if len(self.gums):
            w = self.gum_weight[None, :, None]
            upper = transform_points(skull, self.aligned[self.gums])
            lower = transform_points(jaw, self.aligned[self.gums])
            out[:, fast_index(self.gums)] = lower + w * (upper - lower)
        motions = {"skull": skull, "jaw": jaw, -1: skull, 1: skull}  # what each obstacle moves by
        for side, target_eye, source_eye in self.eyes:
            # the source eyeball's turn within the skull, about the target eyeball's own centre
            turn = np.linalg.inv(skull) @ source_eye.motions(self.source_neutral, source_frames)
            centre = self.aligned[target_eye].mean(0)
            about_centre = np.repeat(np.eye(4)[None], len(turn), axis=0)
            about_centre[:, :3, :3] = turn[:, :3, :3]
            about_centre[:, :3, 3] = centre - turn[:, :3, :3] @ centre
            motions[side] = skull @ about_centre
            out[:, target_eye] = transform_points(motions[side], self.aligned[target_eye])
        if self.followed is not None:
            followed = self.followed.pose(source_frames)
            if self.roots is not None:
                self.roots.correct(followed, out)
            out[:, fast_index(self.followed.vertices)] = followed
        if self.wrap is not None:
            out[:, fast_index(self.attached)] = self.wrap.pose(out)
        if self.lid_attached is not None:
            vertices, columns, ramp = self.lid_attached
            wrapped = out[:, vertices]
            out[:, vertices] = wrapped + ramp * (modelled[:, columns] - wrapped)
        self.coincident.join(out)
        changed = None  # last: nothing may move a vertex back in; then the vertices pushed meanwhile
        before = out.copy() if self.contacts else None
        moved = np.zeros(out.shape[:2], dtype=bool)
        for _ in range(CONTACT_ROUNDS if self.contacts else 0):
            pushed = np.concatenate(
                [obstacle.push_out(out, motions[by], changed) for obstacle, by in self.contacts]
            )
            if len(pushed) == 0:
                break
            changed = np.zeros(out.shape[:2], dtype=bool)
            changed.flat[pushed] = True
            moved |= changed
        if moved.any():
            carry_pushes_over_turned_faces(
                out, before, moved, self.triangles, self.rest_normals, self.faces_of
            )
            self.coincident.join(out)  # a vertex carried along moves its coincident ones with it
        return out
