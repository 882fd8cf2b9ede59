"""Images in and out through OpenImageIO (PNG, JPEG, TIFF, EXR, ...), keeping their bit depth.

Pictures are handled as float32 RGB in [0, 1] (grayscale is spread to three
channels; an alpha channel is kept aside and written back; a CMYK JPEG is
converted to RGB by OpenImageIO, without colour management); ``ImageInfo``
remembers what the file was so a result is written the same way. Luminance
and chroma are YUV with BT.601 weights (the paper's Y of YUV).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stages.core.files import atomic_path


class ImageError(ValueError):
    """An image that cannot be used, with the file named in the message."""


@dataclass(frozen=True)
class ImageInfo:
    format: str  # OpenImageIO type name of the file's pixels: uint8, uint16, half, float
    channels: int
    alpha: np.ndarray | None = None


def read_image(path: str | os.PathLike) -> tuple[np.ndarray, ImageInfo]:
    """(H, W, 3) float32 RGB in [0, 1], and what the file held."""
    import OpenImageIO as oiio

    path = Path(path)
    if not path.is_file():
        raise ImageError(f"{path}: no such image file")
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise ImageError(f"{path}: cannot be read as an image ({' '.join(oiio.geterror().split())})")
    spec = image.spec()
    # An 8-bit file is read as stored and scaled here: OpenImageIO's own conversion to float is this
    # product (level * float32(1 / 255), the same bits for all 256 levels), and reading a 720p PNG so
    # took 12.2-13.0 ms against 21.7-25.1 ms for its floats (one core; a video's analogy job reads 25)
    eight_bit = spec.format == oiio.UINT8
    pixels = image.read_image(oiio.UINT8 if eight_bit else oiio.FLOAT)
    # libjpeg fills a cut-off JPEG with grey and only warns: OpenImageIO keeps that as an error
    problem = " ".join(image.geterror().split())
    image.close()
    if pixels is None or problem:
        detail = f" ({problem})" if problem else ""
        raise ImageError(
            f"{path}: the image data cannot be read, the file is cut off (truncated) or damaged{detail}; "
            "export or copy the file again"
        )
    pixels = np.asarray(pixels).reshape(spec.height, spec.width, spec.nchannels)
    if eight_bit:
        pixels = pixels.astype(np.float32)
        pixels *= np.float32(1 / 255)
    else:
        pixels = pixels.astype(np.float32, copy=False)
    # A CMYK JPEG arrives as RGB (OpenImageIO converts it, without colour management)
    if spec.nchannels > 4:
        raise ImageError(
            f"{path}: {spec.nchannels}-channel images are not supported; save it as RGB, RGBA or grayscale"
        )
    alpha = None
    if spec.nchannels in (2, 4):
        alpha = pixels[..., -1].copy()
        pixels = pixels[..., :-1]
    if pixels.shape[2] == 1:
        pixels = np.repeat(pixels, 3, axis=2)
    info = ImageInfo(str(spec.format), spec.nchannels, alpha)
    # (8-bit levels are in [0, 1] already; contiguous, as OpenCV wants them, where the alpha was cut off)
    return (np.ascontiguousarray(pixels) if eight_bit else np.clip(pixels, 0.0, None)), info


# Every PNG row is filtered by its difference from the row above (libpng's PNG_FILTER_UP) rather than by
# libpng's trial of all five filters on each row. Best of 5 writes at zlib's default level, before and
# after: a 720p 2D result 0.116 -> 0.087 s, a warped 720p intermediate 0.123 -> 0.093 s, a 512 x 512
# picture 0.089 -> 0.078 s, a 544 x 2048 sheet 0.220 -> 0.180 s; the files -0.3 %, -1.0 %, +1.7 % and
# +1.3 %. At level 1 (the intermediates'): 0.067 -> 0.041 s for the warped 720p picture.
PNG_FILTER_UP = 0x20


def write_image(
    path: str | os.PathLike,
    rgb: np.ndarray,
    info: ImageInfo | None = None,
    png_compression: int | None = None,
) -> None:
    """Write float RGB in [0, 1] with the bit depth (and alpha, grayscale) of ``info``; atomically.

    ``png_compression``: zlib's level (0-9) for a PNG, where not OpenImageIO's default (6)."""
    import OpenImageIO as oiio

    path = Path(path)
    info = info or ImageInfo("uint8", 3)
    pixels = np.clip(rgb, 0.0, 1.0) if info.format in ("uint8", "uint16") else rgb
    if info.channels in (1, 2):
        pixels = rgb_to_yuv(pixels)[..., :1]
    if info.alpha is not None and info.alpha.shape == pixels.shape[:2]:
        pixels = np.concatenate([pixels, info.alpha[..., None]], axis=2)
    fmt = info.format if path.suffix.lower() in (".png", ".tif", ".tiff", ".exr") else "uint8"
    if path.suffix.lower() == ".exr" and fmt in ("uint8", "uint16"):
        fmt = "half"
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], fmt)
    spec.attribute("DateTime", "")  # else OpenImageIO stamps the write time: two runs would differ
    if png_compression is not None:
        spec.attribute("png:compressionLevel", png_compression)
    spec.attribute("png:filter", PNG_FILTER_UP)
    buffer = oiio.ImageBuf(spec)
    buffer.set_pixels(oiio.ROI(), np.ascontiguousarray(pixels, dtype=np.float32))
    with atomic_path(path) as tmp:
        if not buffer.write(str(tmp)):
            raise ImageError(f"{path}: cannot be written ({buffer.geterror()})")


# BT.601 RGB <-> YUV (Y in [0, 1], U and V centred on 0).
_TO_YUV = np.array([[0.299, 0.587, 0.114], [-0.14713, -0.28886, 0.436], [0.615, -0.51499, -0.10001]])
_FROM_YUV = np.linalg.inv(_TO_YUV)


def rgb_to_yuv(rgb: np.ndarray) -> np.ndarray:
    return rgb @ _TO_YUV.T.astype(np.float32)


def yuv_to_rgb(yuv: np.ndarray) -> np.ndarray:
    return yuv @ _FROM_YUV.T.astype(np.float32)
