"""Video in and out (issue #32): landmark jitter on still faces, and a 720p video through the workflow.

    python benchmarks/bench_video.py [--london DIR] [--frames 300] [--people 5] [--out FILE]

First the jitter: each of ``--people`` London Set people's neutral photo,
cropped square and scaled to 720 x 720 in the middle of a 1280 x 720 frame,
held still for 60 frames with sensor noise (sigma 3 of 255) and written as an
MPEG-4 video; ``stages.video_capture`` unpacks it, and the figure is the RMS
distance of the 68 points from their mean over the frames (px), as found on
each frame and as the stage writes them (smoothed over time). Issue #32's goal:
at most 0.3 px. Then the workflow a user runs, cold, on a 720p video of
``--frames`` frames of the first person going from neutral to smiling and
back (a cross-fade, every 50 frames), onto the second person's 720p photo:
``snakemake --cores 2 --config inputs=folders pictures=false``. The goal: 300
frames in at most 150 s.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402

WIDTH, HEIGHT = 1280, 720
FPS = 25.0
STILL_FRAMES = 60
NOISE = 3.0


def frame_720p(photo: np.ndarray) -> np.ndarray:
    """A square photo (BGR) scaled to 720 x 720 in the middle of a 1280 x 720 frame, grey around it."""
    import cv2

    side = min(photo.shape[:2])
    top, left = (photo.shape[0] - side) // 2, (photo.shape[1] - side) // 2
    square = cv2.resize(
        photo[top : top + side, left : left + side], (HEIGHT, HEIGHT), interpolation=cv2.INTER_AREA
    )
    out = np.full((HEIGHT, WIDTH, 3), 128, np.uint8)
    start = (WIDTH - HEIGHT) // 2
    out[:, start : start + HEIGHT] = square
    return out


def write_video(path: Path, frames) -> None:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (WIDTH, HEIGHT))
    for frame in frames:
        writer.write(frame)
    writer.release()


def jitter(points: np.ndarray) -> float:
    """RMS distance of the points (N, P, 2) from their mean over the frames, px."""
    return float(np.sqrt(((points - points.mean(0)) ** 2).sum(2).mean()))


def still_jitter(photo: np.ndarray, folder: Path, seed: int) -> tuple[float, float]:
    """(as found on each frame, as written) for one still face."""
    import cv2

    from stages.core.facemesh import FACEMESH_TO_IBUG68, facemesh_points
    from stages.core.landmarks import read_landmarks
    from stages.video_capture import unpack

    rng = np.random.default_rng(seed)
    frame = frame_720p(photo).astype(np.float64)
    noisy = (
        np.clip(frame + rng.normal(0, NOISE, frame.shape), 0, 255).astype(np.uint8)
        for _ in range(STILL_FRAMES)
    )
    write_video(folder / "frames.mp4", noisy)
    paths = unpack(folder / "frames.mp4", folder / "unpacked")
    written = np.stack([read_landmarks(p.with_suffix(".landmarks.json"), dims=2).points for p in paths])
    found = []
    for path in paths:
        rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)
        found.append(facemesh_points(rgb)[FACEMESH_TO_IBUG68] * [WIDTH, HEIGHT])
    return jitter(np.stack(found)), jitter(written)


def workflow_seconds(neutral: np.ndarray, smile: np.ndarray, target: np.ndarray, frames: int, work: Path):
    """Seconds of a cold ``snakemake --cores 2`` on a video of ``frames`` frames, and what it made."""
    import cv2

    capture, character = work / "in" / "captures" / "talk", work / "in" / "targets" / "someone"
    capture.mkdir(parents=True)
    character.mkdir(parents=True)
    rest, smiling = frame_720p(neutral).astype(np.float64), frame_720p(smile).astype(np.float64)
    cv2.imwrite(str(capture / "neutral.png"), rest.astype(np.uint8))
    cv2.imwrite(str(character / "neutral.png"), frame_720p(target))
    share = 0.5 - 0.5 * np.cos(np.pi * np.arange(frames) / 50)  # neutral -> smile -> neutral, 100 frames
    write_video(capture / "frames.mp4", (((1 - s) * rest + s * smiling).astype(np.uint8) for s in share))
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(work)]
    command += ["--cores", "2", "--config", "inputs=folders", "captures_dir=in/captures"]
    command += ["targets_dir=in/targets", "pictures=false"]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True)
    seconds = time.perf_counter() - start
    made = sorted((work / "results" / "talk" / "someone" / "frames").glob("*.png"))
    video = work / "results" / "talk" / "someone" / "animation.mp4"
    return seconds, len(made), video.is_file()


def main() -> None:
    import cv2

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--london", type=Path, default=ROOT.parent / "shared" / "data" / "london-face-set")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--people", type=int, default=5)
    add_out_argument(parser, "bench_video")
    args = parser.parse_args()
    if not (args.london / "neutral_front").is_dir():
        sys.exit(f"no London Set at {args.london} (neutral_front/); pass --london")
    found = sorted(p.stem.split("_")[0] for p in (args.london / "neutral_front").glob("*_03.jpg"))
    people = found[: args.people]
    figures = Figures("bench_video")
    rows = figures.table(
        "jitter",
        f"A still face in {STILL_FRAMES} frames of 720p video (noise sigma {NOISE:g}): the 68 points' RMS "
        "distance from their mean (px), as found on each frame and as written (smoothed over time)",
        ["person", "as found", "as written"],
    )  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="bench_video_") as tmp:
        for k, person in enumerate(people):
            folder = Path(tmp) / f"still_{person}"
            folder.mkdir()
            photo = cv2.imread(str(args.london / "neutral_front" / f"{person}_03.jpg"))
            found, written = still_jitter(photo, folder, seed=k)
            rows.append([person, round(found, 3), round(written, 3)])
            print(person, "jitter as found", round(found, 3), "as written", round(written, 3))
        figures.number("jitter as written: worst person (px)", max(r[2] for r in rows))
        figures.number("jitter as found: worst person (px)", max(r[1] for r in rows))

        def photo(folder, person, shot):
            return cv2.imread(str(args.london / folder / f"{person}_{shot}.jpg"))

        seconds, made, video = workflow_seconds(
            photo("neutral_front", people[0], "03"), photo("smiling_front", people[0], "08"),
            photo("neutral_front", people[1], "03"), args.frames, Path(tmp) / "workflow",
        )  # fmt: skip
    figures.number(f"workflow: {args.frames} frames of 720p video, cold (s)", round(seconds, 1))
    figures.number("workflow: result frames", made)
    figures.number("workflow: animation.mp4 written", video)
    print("workflow", round(seconds, 1), "s for", made, "frames; animation.mp4:", video)
    figures.write(args.out)


if __name__ == "__main__":
    main()
