"""Outputs kept by the content of what made them: the pictures and scores of frames that did not change.

Snakemake decides what reruns before anything runs, and by whole files. A
transfer job writes its frames into one folder, so editing one frame of it
reruns every sheet, picture and score that reads that folder, though only one
frame's changed (issue #31: a one-frame edit of 30 frames onto two targets
spent 27 of its 36 s redrawing sheets and pictures of frames nobody touched).
A stage given a cache folder keys each unit of its work (one sheet, one frame's
views, one frame's scores) by a SHA-256 of everything it is made of: the arrays
and words it reads, and the source of the code that makes it with the versions
of the libraries that draw it. Where that key was made before it takes the
stored result, byte for byte, and does not render or score again.

The folder is the workflow's ``<results>/.cache``, outside every rule's outputs;
deleting it costs only time.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from importlib import metadata
from pathlib import Path

import numpy as np

from stages.core.files import atomic_path, write_npy_atomically, write_text_atomically


class OutputCache:
    """Files, JSON rows and arrays stored under the key of what made them; ``folder`` None keeps nothing."""

    def __init__(self, folder: Path | None, code: list[str], libraries: tuple[str, ...] = ()):
        """``code``: the source files whose logic makes the outputs; ``libraries``: distributions whose
        versions change them (a renderer)."""
        self.folder = folder
        made_by = hashlib.sha256()
        for path in sorted(code):
            made_by.update(Path(path).read_bytes())
        for name in libraries:
            made_by.update(f"{name}={metadata.version(name)}".encode())
        self.made_by = made_by.digest()

    def key(self, *parts) -> str:
        """The key of a unit of work made of ``parts``: arrays, words, numbers, bytes and lists of them."""
        digest = hashlib.sha256(self.made_by)
        for part in parts:
            _feed(digest, part)
        return digest.hexdigest()

    def take(self, key: str, out: Path) -> bool:
        """Write the file stored under ``key`` to ``out``; False where there is none."""
        stored = self._entry(key, out.suffix)
        if stored is None or not stored.is_file():
            return False
        with atomic_path(out) as tmp:
            shutil.copyfile(stored, tmp)
        return True

    def keep(self, key: str, out: Path) -> None:
        """Store the file ``out`` under ``key``."""
        stored = self._entry(key, out.suffix)
        if stored is not None:
            with atomic_path(stored) as tmp:
                shutil.copyfile(out, tmp)

    def take_row(self, key: str) -> dict | None:
        stored = self._entry(key, ".json")
        try:
            return json.loads(stored.read_text()) if stored is not None and stored.is_file() else None
        except (OSError, ValueError):  # unreadable (a disk error, a hand edit): made again
            return None

    def keep_row(self, key: str, row: dict) -> None:
        stored = self._entry(key, ".json")
        if stored is not None:
            write_text_atomically(stored, json.dumps(row))

    def take_array(self, key: str) -> np.ndarray | None:
        stored = self._entry(key, ".npy")
        try:
            return np.load(stored) if stored is not None and stored.is_file() else None
        except (OSError, ValueError, EOFError):  # unreadable: made again
            return None

    def keep_array(self, key: str, array: np.ndarray) -> None:
        stored = self._entry(key, ".npy")
        if stored is not None:
            write_npy_atomically(stored, array)

    def _entry(self, key: str, suffix: str) -> Path | None:
        return None if self.folder is None else self.folder / key[:2] / f"{key}{suffix}"


def mesh_parts(mesh) -> list:
    """What a mesh (core.mesh_io.Mesh) gives a key: its vertices and faces."""
    return [mesh.vertices, mesh.face_vertex_counts, mesh.face_vertex_indices]


def _feed(digest, part) -> None:
    """Each part typed and sized, so that no two different lists of parts feed the same bytes."""
    if isinstance(part, np.ndarray):
        data = np.ascontiguousarray(part).tobytes()
        head = f"array {part.dtype.str} {part.shape} {len(data)}"
    elif isinstance(part, (list, tuple)):
        digest.update(f"list {len(part)};".encode())
        for item in part:
            _feed(digest, item)
        return
    elif isinstance(part, bytes):
        data, head = part, f"bytes {len(part)}"
    else:
        data = str(part).encode()
        head = f"{type(part).__name__} {len(data)}"
    digest.update(f"{head};".encode())
    digest.update(data)
