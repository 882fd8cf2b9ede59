"""A 2D result's frames as one video, ``animation.mp4``, at its video capture's frame rate.

Beside the PNG frames (which stay the result, lossless), a video to play and
hand on: MPEG-4 (OpenCV's ``mp4v``, which every OpenCV build writes), at the
frame rate of the capture's video (its ``video.json``, stages/video_capture.py)
and the size of the frames. Written to a temporary name and moved into place,
so that a killed job leaves no half video.

    python -m stages.animation_video --frames-dir DIR --video-info video.json --out animation.mp4
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path
from stages.core.overlap import in_order
from stages.core.video import VideoError

FOURCC = "mp4v"


def encode(frames: list[Path], fps: float, out: Path) -> None:
    """Write ``frames`` (images of one size, in order) as an MPEG-4 video at ``fps``."""
    import cv2

    if not frames:
        raise VideoError(f"{out}: no frames to write")
    first = cv2.imread(str(frames[0]), cv2.IMREAD_COLOR)
    if first is None:
        raise VideoError(f"{frames[0]}: not an image OpenCV can read")
    height, width = first.shape[:2]
    with atomic_path(out) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), fps, (width, height))
        if not writer.isOpened():
            raise VideoError(f"{out}: OpenCV cannot write an {FOURCC} video here")
        try:
            # the next frames are read on two threads while this one encodes: bench_video's 300 frames
            # of 720p video 4.2-4.4 s -> 2.6-2.9 s (three runs each, alternating), the same file
            read = in_order(lambda path: cv2.imread(str(path), cv2.IMREAD_COLOR), frames[1:])
            for path, image in zip(frames, itertools.chain([first], read), strict=True):
                if image is None or image.shape[:2] != (height, width):
                    raise VideoError(f"{path}: not a {width} x {height} image like the first frame")
                writer.write(image)
        finally:
            writer.release()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.animation_video", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--frames-dir", required=True, type=Path, help="the result's frames, named in time order"
    )
    parser.add_argument("--video-info", required=True, type=Path, help="the capture's video.json")
    parser.add_argument("--out", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        fps = float(json.loads(args.video_info.read_text())["fps"])
        frames = sorted(p for p in args.frames_dir.iterdir() if p.suffix.lower() == ".png")  # a 2D result's
        encode(frames, fps, args.out)

    return run_stage(parser, argv, work, errors=(VideoError,))


if __name__ == "__main__":
    exit_now(main())
