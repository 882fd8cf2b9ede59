"""Make the real-face demo's sample (stages/datasets/demo_sample/) from ../shared/data: run once, by hand.

    python workflow/scripts/make_demo_sample.py [--ict ../shared/data/ict-facekit] \\
        [--london ../shared/data/london-face-set]

ICT FaceKit (MIT): the face region's polygons and UVs, the neutral faces of the
ICT capture's actor and of its two targets, and the nine expression offsets its
performance uses (the model is additive: one offset per expression serves every
identity), as float32 in ``ict_face.npz``. London Set (CC BY 4.0): two people's
neutral and smiling photos, cropped and scaled to the paper's 311 x 419, as
JPEG. The licences go beside them.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from stages.core.image_io import read_image, write_image  # noqa: E402
from stages.datasets.ict_capture import ACTOR, PERFORMANCE, TARGETS  # noqa: E402
from stages.datasets.ict_facekit import FACE_REGION_VERTICES, ICTFaceKit  # noqa: E402
from stages.datasets.london import paper_sized  # noqa: E402

OUT = ROOT / "stages" / "datasets" / "demo_sample"
PEOPLE = ("001", "002")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--london", type=Path, default=ROOT.parent / "shared" / "data" / "london-face-set")
    args = parser.parse_args()
    kit = ICTFaceKit(args.ict)
    face = kit.face_region()
    expressions = sorted({name for name, *_ in PERFORMANCE})
    people = {"actor": ACTOR, **TARGETS}
    np.savez_compressed(
        OUT / "ict_face.npz",
        face_vertex_counts=face.face_vertex_counts.astype(np.int32),
        face_vertex_indices=face.face_vertex_indices.astype(np.int32),
        corner_uvs=face.corner_uvs.astype(np.float32),
        landmark_vertices=np.asarray(kit.info["idx_to_landmark_verts"], dtype=np.int32),
        people=np.array(list(people)),
        neutrals=np.stack([kit.vertices(identity=w)[:FACE_REGION_VERTICES] for w in people.values()]).astype(
            np.float32
        ),
        expressions=np.array(expressions),
        offsets=np.stack([kit.delta(name)[:FACE_REGION_VERTICES] for name in expressions]).astype(np.float32),
    )
    shutil.copy(args.ict / "LICENSE", OUT / "LICENSE-ICT-FaceKit")
    for person in PEOPLE:
        for kind, name in (("neutral_front", f"{person}_03.jpg"), ("smiling_front", f"{person}_08.jpg")):
            photo = paper_sized(read_image(args.london / kind / name)[0])
            write_image(
                OUT / f"london_{person}_{'neutral' if kind == 'neutral_front' else 'smile'}.jpg", photo
            )
    shutil.copy(args.london / "LICENSE.md", OUT / "LICENSE-London-Set.md")
    for path in sorted(OUT.iterdir()):
        print(f"{path.name}: {path.stat().st_size / 1e3:.0f} kB")


if __name__ == "__main__":
    main()
