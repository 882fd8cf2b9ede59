"""The 3D correspondence chain in memory: what the workflow runs stage by stage with files.

alignment -> cylindrical projection -> mesh image -> resampling -> topology
correction; then :class:`stages.retarget.Retargeter` maps frames. Used by the
tests and benchmarks, and by anyone scripting the method without the workflow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.core.cylinder import CylinderFrame, cylindrical_mesh, face_frame
from stages.core.landmarks import Landmarks, shared_feature_points
from stages.core.mesh_image_file import ImageExtent
from stages.core.mesh_io import Mesh
from stages.core.part_motion import PartMotion
from stages.core.similarity import apply_transform, similarity_transform
from stages.mesh_image import mesh_image
from stages.refine import refine_correspondence
from stages.resample import resample, sample_exact, sample_mesh_image
from stages.retarget import Retargeter, character_motion, lips_of, skin_retargeter
from stages.topology import correct_topology


@dataclass
class Correspondence:
    to_source: np.ndarray  # 4 x 4: target onto source
    frame: CylinderFrame
    matched: np.ndarray  # per source vertex
    reduced_source: Mesh
    kept: np.ndarray
    resampled_target: Mesh
    dense: bool = False  # every source vertex matched (refined): no harmonic guess for hidden vertices
    sides: tuple[np.ndarray, np.ndarray] | None = None  # the target's and source's lips (retarget.lips_of)

    def retargeter(
        self,
        target: Mesh | None,
        method: str = "vtc",
        frames: int | None = None,
        face_names=None,
        motion: PartMotion | None = None,
    ) -> Retargeter:
        """Frames onto the target's own mesh (or, with None, the reduced source topology); with a
        character's ``motion`` (:meth:`character_motion`), onto its skin alone.

        ``frames``: how many it will map, where known (it picks the sparse solver);
        ``face_names``: the target's face names, which keep touching parts apart in the weld.
        """
        reduced, kept, resampled = self.reduced_source, self.kept, self.resampled_target
        if target is None:
            return Retargeter(reduced, kept, resampled, method=method, frames=frames)
        aligned = apply_transform(self.to_source, target.vertices)
        correspondence = (reduced, kept, resampled)
        return skin_retargeter(correspondence, aligned, target, self.frame, motion, method, frames,
                               face_names, self.dense, self.sides_of(target))  # fmt: skip

    def character_motion(self, target, parts, target_landmarks, source, source_parts, source_landmarks,
                         face_names=None):  # fmt: skip
        """How the target's parts other than its skin move (stages.retarget.character_motion); with the
        ``face_names`` that :meth:`retargeter` then takes, its skin is bound once for both."""
        aligned = apply_transform(self.to_source, target.vertices)
        frame = None if self.dense else self.frame  # the refined correspondence matches the hidden skin
        correspondence = (self.reduced_source, self.kept, self.resampled_target)
        return character_motion(target, aligned, parts, target_landmarks, source, source_parts,
                                source_landmarks, frame, correspondence, self.sides_of(target),
                                face_names)  # fmt: skip

    def sides_of(self, target: Mesh):
        """The lips' sides (``sides``) where ``target`` is the mesh they were found on, else None."""
        if self.sides is None or len(self.sides[0]) != target.n_vertices:
            return None
        return self.sides

    def to_target_frame(self, points: np.ndarray) -> np.ndarray:
        return apply_transform(np.linalg.inv(self.to_source), points)


def correspond(
    source: Mesh,
    source_landmarks: Landmarks,
    target: Mesh,
    target_landmarks: Landmarks,
    width: int = 2048,
    sampler: str = "mesh_image",
    correspondence: str = "paper",
) -> Correspondence:
    """``correspondence``: ``paper`` (the paper's chain) or ``refined`` (then stages/refine.py)."""
    on_source, on_target = shared_feature_points(source_landmarks, target_landmarks)
    to_source = similarity_transform(on_target, on_source)
    aligned = target.with_vertices(apply_transform(to_source, target.vertices))
    aligned_landmarks = target_landmarks.mapped(lambda p: apply_transform(to_source, p))
    frame = face_frame(source_landmarks)
    target_unrolled = cylindrical_mesh(aligned, frame)
    if sampler == "mesh_image":
        used = target_unrolled.vertices[np.unique(target_unrolled.face_vertex_indices)]
        extent = ImageExtent.around(used, width)
        xyz, covered = mesh_image(target_unrolled, frame, extent)

        def sample(sv):
            return sample_mesh_image(xyz, covered, extent, sv)
    else:

        def sample(sv):
            return sample_exact(target_unrolled, aligned.vertices, sv)

    points, matched = resample(source, source_landmarks, aligned, aligned_landmarks, frame, sample)
    if correspondence == "refined":
        points = refine_correspondence(source, source_landmarks, aligned, aligned_landmarks).points
        matched = np.ones(source.n_vertices, dtype=bool)
    reduced, kept = correct_topology(source, matched)
    resampled = reduced.with_vertices(points[kept])
    sides = lips_of(target, target_landmarks, source, source_landmarks)
    dense = correspondence == "refined"
    return Correspondence(to_source, frame, matched, reduced, kept, resampled, dense, sides)
