"""Every file a stage writes appears whole or not at all: written beside its place, then renamed into it.

A job killed mid-write (SIGKILL, power loss) then leaves either the old file
or none, never half of one that a rerun would take for a result. Writers that
want a path of their own (OpenImageIO, USD, pymeshlab, OpenCV's video writer)
write to the path ``atomic_path`` gives; it keeps the suffix, which is how
they pick the format.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """A hidden temporary path beside ``path`` (its folder made): renamed onto ``path`` if the block
    finishes, deleted if it raises."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{os.getpid()}{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomically(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def write_json_atomically(path: str | os.PathLike, document) -> None:
    """The project's JSON: one-space indents, a final newline (small diffs, readable by hand)."""
    write_text_atomically(path, json.dumps(document, indent=1) + "\n")


def write_npz_atomically(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        np.savez(tmp, **arrays)


def write_npy_atomically(path: str | os.PathLike, array: np.ndarray) -> None:
    with atomic_path(path) as tmp:
        np.save(tmp, array)
