"""Memory and time a frame job asks its scheduler for, from the sizes of its inputs.

A SLURM or Kubernetes executor kills a job that outgrows its request, so the
per-chunk jobs (3D transfer, 2D analogy) ask for what their inputs need
instead of one figure for every capture. Sizes come from file headers (a
photo's width and height, a PLY's or OFF's vertex count, an OBJ's vertex
lines), read when the workflow plans its jobs. The models below were fitted
on this project's machine, and they round up:

- 3D, ``python -m stages.retarget``: about 350 MB for Python and its
  libraries (the demo's jobs peak at 317 MB), 4.1 kB per vertex for the
  factored system (``benchmarks/bench_large.py``: 271, 369 and 575 MB at
  26.7k, 50.6k and 100.1k vertices), and 24 bytes per vertex and frame for
  each of the frames read and the results held. ICT FaceKit's face (9.4k
  vertices) onto a 12.3k-vertex target, 8 frames: 337 MB.
- 2D, ``python -m stages.analogy2d``: 350 MB (the demo's jobs: 319 MB), plus
  4.1 kB per pixel of the solved face region. The factorization's time grows
  as that count to the power 1.5. London Set photos, whose face region is
  15 % of the image: 1.44 GB and 7 s a frame at 1350 x 1350, 4.85 GB and 58 s
  at 2700 x 2700, when cholespy factored them; the model still rests on
  those figures, which round up the present 1.37 GB and 5 s, 4.54 GB and
  22 s (feral, ``/usr/bin/time -v python -m stages.analogy2d``, one frame).
  Since the face region is known only once the landmarks are, the request
  assumes it covers half of the larger photo.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

from stages.core.mesh_io import read_mesh_header

FACE_SHARE = 0.5  # of a photo's pixels assumed to be solved for (London Set photos: 0.15)
FLOOR_MB, FLOOR_MINUTES = 750, 30  # the demo's jobs peak at 317-319 MB


def _unchanged_file(read):
    """``read(path)``, remembered while the file keeps its size and time: the workflow asks twice for
    every frame job (memory and time), and an OBJ's vertex lines are read in full each time."""
    remembered = functools.lru_cache(maxsize=256)(lambda path, _stamp: read(Path(path)))

    @functools.wraps(read)
    def read_once(path) -> int:
        path = Path(path)
        if not path.is_file():
            return 0
        status = path.stat()
        return remembered(str(path.resolve()), (status.st_size, status.st_mtime_ns))

    return read_once


@_unchanged_file
def photo_pixels(path: Path) -> int:
    """Width x height from the photo's header; 0 where it cannot be read."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    if image is None:
        return 0
    spec = image.spec()
    image.close()
    return spec.width * spec.height


@_unchanged_file
def mesh_vertex_count(path: Path) -> int:
    """The vertex count a mesh file declares (PLY, OFF) or holds (OBJ's ``v`` lines).

    Other formats (STL) are estimated from the file's size: a binary STL
    stores 50 bytes per triangle, and a closed mesh has about half as many
    vertices as triangles.
    """
    declared = read_mesh_header(path).vertices
    if declared is not None:
        return declared
    return path.stat().st_size // 100


def request(mem_mb: float, seconds: float) -> dict[str, int]:
    """The resources to ask for: the estimates rounded up, twice the time (for a busy node), floors."""
    minutes = math.ceil(2 * seconds / 60)
    return {"mem_mb": max(FLOOR_MB, math.ceil(mem_mb)), "runtime": max(FLOOR_MINUTES, minutes)}


def mesh_job(source_neutral: Path, target_neutral: Path, frames: int) -> dict[str, int]:
    """``mem_mb`` and ``runtime`` (minutes) of a 3D transfer job of ``frames`` frames."""
    source, target = mesh_vertex_count(source_neutral), mesh_vertex_count(target_neutral)
    mem_mb = 350 + 4.1e-3 * max(source, target) + 2 * 24e-6 * source * frames
    # the factorization took 4.1 s at 100k vertices, growing as about the count to the power 1.8,
    # and a frame 1.2 s with its files
    seconds = 4.1 * (max(source, target) / 1e5) ** 1.8 + 1.2 * frames * source / 1e5
    return request(mem_mb, seconds)


def photo_job(source_neutral: Path, target_neutral: Path, frames: int) -> dict[str, int]:
    """``mem_mb`` and ``runtime`` (minutes) of a 2D analogy job of ``frames`` photos."""
    solved = FACE_SHARE * max(photo_pixels(source_neutral), photo_pixels(target_neutral))
    mem_mb = 350 + 4.1e-3 * solved
    # 0.5 s a frame besides the factorization, which took 58 s for 1.12M solved pixels
    seconds = frames * (0.5 + 58.0 * (solved / 1.12e6) ** 1.5)
    return request(mem_mb, seconds)
