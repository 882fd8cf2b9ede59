"""A 2D capture as one video file: its frames unpacked as photos, each with its tracked landmarks.

A photo capture folder may hold ``frames.mp4`` (``.mov``, ``.avi``, ``.mkv``,
``.webm``: what OpenCV reads) instead of a ``frames/`` folder. Frame k is the
video's k-th frame, written as a lossless PNG ``f0000.png``, ... into
``<results_dir>/<capture>/video_frames/``, never beside the capture, with:

- ``<frame>.landmarks.json``: FaceMesh's points found on each frame
  (core/facemesh.py) and **tracked over time**: smoothed, so that a still
  face does not jitter and a blink is kept, by a one-euro filter (Casiez et
  al., CHI 2012) whose cutoff rises with the points' speed above the speed
  the detector's own wander makes, run forwards and backwards and averaged,
  so that it does not lag; a frame where no face is found takes its
  neighbours' points, linearly in time (listed in ``video.json``). A video
  without any face is an error. On still faces (five London Set people, 60
  frames of 720p video each, with noise) the 68 points jitter 0.22-0.43 px
  RMS as found and 0.07-0.25 px smoothed (docs/benchmarks.md): what is left
  is the detector's slow wander (its track's autocorrelation is 0.78 one
  frame apart, 0.12 eight frames apart), which a filter that keeps a blink
  cannot take out. Cropping each frame where the last one's
  points lie (MediaPipe's tracking) jittered more (0.37 px against 0.21 on a
  small photo), since the crop follows the points' own noise, and a crop from
  the detection boxes smoothed over time changed nothing measurable.
- ``video.json``: the file it came from, its frame rate, size and frames,
  which the workflow's ``animation.mp4`` is written at (stages/animation_video.py).

The rest of the workflow then sees an ordinary photo capture, whose frames
have landmark files beside them.

    python -m stages.video_capture --video frames.mp4 --out-dir DIR
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.files import atomic_path, write_json_atomically
from stages.core.landmarks import LandmarkError, write_landmarks
from stages.core.overlap import Background
from stages.core.video import VideoError, frame_names, read_frames, video_info

# One-euro filter: the cutoff (Hz) of a still face, how fast it rises with the points' speed (eye distances
# per second) above what the detector's own wander makes (SPEED_FLOOR), and the cutoff of that speed. On
# still 720p faces (bench_video's five, their FaceMesh tracks kept), a blink-like pulse of 8 px over 8
# frames and a 0.5 Hz nod of 5 px: without the floor, (0.3, 20, 3) left 0.127-0.346 px of jitter, kept
# 93 % of the pulse and followed the nod within 0.20 px; the wander's own speed (a median 0.02-0.04 eye
# distances a second) raised a still face's cutoff to 0.7-1.0 Hz. With it, these leave 0.071-0.253 px,
# keep 94 % and follow the nod within 0.41 px (a floor of 0.15, from 0.1 Hz and 20 Hz more: 0.18 px,
# 91 %, 0.67 px).
MIN_CUTOFF = 0.2
SPEED_CUTOFF = 30.0
SPEED_FLOOR = 0.1
DERIVATIVE_CUTOFF = 3.0


def one_euro(points: np.ndarray, fps: float, scale: float) -> np.ndarray:
    """(N, P, 2) points over N frames, filtered in time (one direction): each step moves a point part of
    the way to its new position, a part that grows with its smoothed speed above SPEED_FLOOR (``scale``:
    what one unit of speed is, the eye distance in pixels)."""

    def share(cutoff):
        return 1.0 / (1.0 + fps / (2 * np.pi * cutoff))

    out = np.empty_like(points)
    out[0] = points[0]
    speed = np.zeros(points.shape[1])
    for k in range(1, len(points)):
        step = np.linalg.norm(points[k] - out[k - 1], axis=1) * fps / scale
        speed += share(DERIVATIVE_CUTOFF) * (step - speed)
        part = share(MIN_CUTOFF + SPEED_CUTOFF * np.maximum(speed - SPEED_FLOOR, 0.0))[:, None]
        out[k] = out[k - 1] + part * (points[k] - out[k - 1])
    return out


def smoothed(points: np.ndarray, fps: float) -> np.ndarray:
    """:func:`one_euro` forwards and backwards, averaged: a filter that lags neither way."""
    scale = float(np.median(np.linalg.norm(points[:, 263] - points[:, 33], axis=1)))  # outer eye corners
    forwards = one_euro(points, fps, scale)
    backwards = one_euro(points[::-1], fps, scale)[::-1]
    return (forwards + backwards) / 2


def filled(points: list[np.ndarray | None], source: Path) -> tuple[np.ndarray, list[int]]:
    """(N, 468, 2): each frame's points, a frame without a face given its neighbours' (linearly in time)."""
    found = [k for k, p in enumerate(points) if p is not None]
    if not found:
        raise LandmarkError(
            f"{source}: no face found in any frame; give the frames as photos with landmark files instead"
        )
    known = np.stack([points[k] for k in found])
    times = np.arange(len(points))
    flat = known.reshape(len(found), -1)
    out = np.stack([np.interp(times, found, flat[:, c]) for c in range(flat.shape[1])], axis=1)
    return out.reshape(len(points), *known.shape[1:]), sorted(set(range(len(points))) - set(found))


def unpack(video: Path, out_dir: Path) -> list[Path]:
    """Write the video's frames, their landmarks and video.json into ``out_dir``; returns the frames."""
    import cv2

    from stages.core.facemesh import facemesh_landmarks, facemesh_points

    info = video_info(video)
    names = frame_names(info["frames"])
    out_dir.mkdir(parents=True, exist_ok=True)

    def write_png(path: Path, rgb: np.ndarray) -> None:
        with atomic_path(path) as tmp:  # whole or not at all, as every file a stage writes
            if not cv2.imwrite(str(tmp), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
                raise VideoError(f"{path}: OpenCV cannot write this frame there (disk full? permissions?)")

    paths, points = [], []
    # each frame's PNG is written on a thread of its own while this one decodes and finds the landmarks
    # of the next: bench_video's 300 frames of 720p video 7.0-10.2 s -> 5.7-7.2 s (three runs each,
    # alternating), the same files
    with Background() as background:
        for k, rgb in enumerate(read_frames(video)):
            if k >= len(names):
                raise VideoError(
                    f"{video}: holds more frames than its container says ({len(names)}); re-encode it"
                )
            path = out_dir / f"{names[k]}.png"
            background.submit(write_png, path, rgb)
            found = facemesh_points(rgb)
            points.append(None if found is None else found * [rgb.shape[1], rgb.shape[0]])
            paths.append(path)
    if len(paths) < len(names):
        raise VideoError(
            f"{video}: {len(paths)} frames decoded of the {len(names)} its container says; re-encode it"
        )
    track, missing = filled(points, video)
    for path, pixels in zip(paths, smoothed(track, info["fps"]), strict=True):
        write_landmarks(facemesh_landmarks(pixels, pixels), path.with_suffix(".landmarks.json"))
    write_json_atomically(
        out_dir / "video.json",
        {"video": str(video), **info, "names": names, "frames without a face (points filled in)": missing},
    )
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.video_capture", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--video", required=True, type=Path)
    parser.add_argument("--out-dir", required=True, type=Path)
    return run_stage(
        parser, argv, lambda args: unpack(args.video, args.out_dir), errors=(VideoError, LandmarkError)
    )


if __name__ == "__main__":
    exit_now(main())
