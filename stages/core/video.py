"""Videos as OpenCV reads them: what a video holds (frames, frame rate, size), its frames in order, and
the names its frames get (stages/video_capture.py, and the inputs' registry, which plans their jobs)."""

from __future__ import annotations

from pathlib import Path

VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v")


class VideoError(ValueError):
    """A video that cannot be read; the message names the file."""


def frame_names(count: int) -> list[str]:
    """f0000, f0001, ...: as many digits as the count needs (at least four), so that names sort in time."""
    width = max(4, len(str(max(count - 1, 0))))
    return [f"f{k:0{width}d}" for k in range(count)]


def video_info(path: Path) -> dict:
    """The video's frame count (as its container gives it), frame rate and size; an unreadable file is
    a :class:`VideoError` naming it."""
    import cv2

    if not path.is_file():
        raise VideoError(f"{path}: no such video file")
    video = cv2.VideoCapture(str(path))
    try:
        count = int(video.get(cv2.CAP_PROP_FRAME_COUNT)) if video.isOpened() else 0
        fps = float(video.get(cv2.CAP_PROP_FPS)) if video.isOpened() else 0.0
        size = [int(video.get(cv2.CAP_PROP_FRAME_WIDTH)), int(video.get(cv2.CAP_PROP_FRAME_HEIGHT))]
    finally:
        video.release()
    if count <= 0 or not fps > 0:
        raise VideoError(
            f"{path}: not a video OpenCV can read (no frames or no frame rate); give the frames as "
            "photos in frames/ instead, or re-encode it (ffmpeg -i IN -c:v libx264 frames.mp4)"
        )
    return {"frames": count, "fps": fps, "size": size}


def read_frames(path: Path):
    """The video's frames, RGB uint8 (H, W, 3), in order."""
    import cv2

    video = cv2.VideoCapture(str(path))
    try:
        while True:
            ok, bgr = video.read()
            if not ok:
                return
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        video.release()
