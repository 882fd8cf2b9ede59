"""Text files written atomically: a temporary file beside the target, renamed into place.

A job killed mid-write (SIGKILL, power loss) then leaves either the old file
or none, never half of one that a rerun would take for a result.
"""

from __future__ import annotations

import os
from pathlib import Path


def write_text_atomically(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` (creating its folder) so that it appears whole or not at all."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(text)
    tmp.replace(path)
