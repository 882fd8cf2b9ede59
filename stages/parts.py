"""A character's parts and their roles: skin, eyeballs, teeth, gums, tongue, attached (core/parts.py).

    python -m stages.parts --mesh T.obj --landmarks T_landmarks.json --out parts.json [--parts given.json]

writes every part with its role in the ``parts.json`` schema: the one given
(default: ``parts.json`` beside the mesh), checked against the mesh, or the
detected one. Correct it, save it as ``parts.json`` beside the neutral, and
rerun: the frames follow.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

from stages.core.cli import exit_now, run_stage
from stages.core.landmarks import LandmarkError, read_landmarks
from stages.core.mesh_io import MeshError
from stages.core.parts import PartsError, detect_roles, find_parts, read_named_mesh, read_parts, write_parts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m stages.parts", description=__doc__.split("\n")[0])
    parser.add_argument("--mesh", required=True, type=Path)
    parser.add_argument("--landmarks", required=True, type=Path, help="the mesh's landmarks, as used")
    parser.add_argument("--parts", type=Path, help="default: parts.json beside the mesh, else detect")
    parser.add_argument("--out", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        mesh, names = read_named_mesh(args.mesh)
        given = args.parts or args.mesh.with_name("parts.json")
        if given.is_file():
            parts = read_parts(given, mesh.n_vertices)
        else:
            parts = detect_roles(mesh, find_parts(mesh, names), read_landmarks(args.landmarks)).parts
        write_parts(parts, args.out)
        roles = Counter(p.role for p in parts)
        print(
            f"{args.mesh}: {len(parts)} parts ({', '.join(f'{n} {r}' for r, n in roles.items())})",
            file=sys.stderr,
        )

    return run_stage(parser, argv, work, errors=(MeshError, LandmarkError, PartsError))


if __name__ == "__main__":
    exit_now(main())
