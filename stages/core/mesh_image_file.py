"""The mesh image's file: float32 xyz plus coverage in an EXR, and the extent that maps pixels to (s, v).

Written by the mesh image stage, read by the resampling; the extent is kept in
the EXR header (``expression_analogy:extent``) so the file stands on its own.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.files import atomic_path

MARGIN = 0.02  # fraction of the extent added on every side


@dataclass(frozen=True)
class ImageExtent:
    """The rectangle of unrolled (s = u * radius, v) space an image covers, and its size."""

    s0: float
    s1: float
    v0: float
    v1: float
    width: int
    height: int

    @classmethod
    def around(cls, unrolled: np.ndarray, width: int) -> ImageExtent:
        low, high = unrolled[:, :2].min(0), unrolled[:, :2].max(0)
        pad = MARGIN * (high - low)
        low, high = low - pad, high + pad
        height = max(1, round(width * (high[1] - low[1]) / (high[0] - low[0])))
        return cls(float(low[0]), float(high[0]), float(low[1]), float(high[1]), int(width), int(height))

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        s = self.s0 + (np.arange(self.width) + 0.5) * (self.s1 - self.s0) / self.width
        v = self.v1 - (np.arange(self.height) + 0.5) * (self.v1 - self.v0) / self.height
        return s, v

    def to_pixel(self, s: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Continuous (column, row) coordinates of (s, v), pixel centres at integers."""
        col = (np.asarray(s) - self.s0) / (self.s1 - self.s0) * self.width - 0.5
        row = (self.v1 - np.asarray(v)) / (self.v1 - self.v0) * self.height - 0.5
        return col, row

    def to_json(self) -> dict:
        return dict(s0=self.s0, s1=self.s1, v0=self.v0, v1=self.v1, width=self.width, height=self.height)

    @classmethod
    def from_json(cls, data: dict) -> ImageExtent:
        return cls(**{k: data[k] for k in ("s0", "s1", "v0", "v1", "width", "height")})


# The image this process wrote last, by its file's identity: the correspondence job writes the mesh
# image and resamples it in one process (stages.one_process), and reading 45 MB of EXR back cost 0.2 s
# of its 3 s. What the file holds is what was written (float32 kept exactly, coverage as 0 or 1).
_written: dict[tuple, tuple[np.ndarray, np.ndarray, ImageExtent]] = {}


def _identity(path: Path) -> tuple:
    status = os.stat(path)
    return str(Path(path).resolve()), status.st_ino, status.st_size, status.st_mtime_ns


def write_exr(path: Path, xyz: np.ndarray, covered: np.ndarray, extent: ImageExtent) -> None:
    import OpenImageIO as oiio

    pixels = np.concatenate([xyz, covered[..., None].astype(np.float32)], axis=2)
    spec = oiio.ImageSpec(extent.width, extent.height, 4, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B", "A")
    spec.attribute("compression", "zip")
    spec.attribute("expression_analogy:extent", json.dumps(extent.to_json()))
    spec.attribute("DateTime", "")  # else OpenImageIO stamps the write time: two runs would differ
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise OSError(f"{path}: cannot write EXR ({oiio.geterror()})")
    _written.clear()
    _written[_identity(path)] = (pixels[..., :3], pixels[..., 3] > 0.5, extent)


def read_exr(path: Path) -> tuple[np.ndarray, np.ndarray, ImageExtent]:
    import OpenImageIO as oiio

    try:
        return _written[_identity(path)]
    except (OSError, KeyError):
        pass
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise OSError(f"{path}: cannot read the mesh image ({oiio.geterror()})")
    spec = image.spec()
    pixels = image.read_image(oiio.FLOAT)
    extent = ImageExtent.from_json(json.loads(spec.getattribute("expression_analogy:extent")))
    image.close()
    return pixels[..., :3], pixels[..., 3] > 0.5, extent
