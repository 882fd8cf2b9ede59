"""A 2D capture as one video: unpacked into photos with landmarks smoothed over time, its result as a
video too (stages/video_capture.py, stages/animation_video.py), and an unreadable video named."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.workflow_runs import snakemake

SAMPLE = Path(__file__).resolve().parents[1] / "stages" / "datasets" / "demo_sample"
FPS = 25.0


def london(name: str) -> np.ndarray:
    """A shipped London Set photo (BGR), cropped to even sides: video codecs keep only even sizes."""
    import cv2

    image = cv2.imread(str(SAMPLE / f"{name}.jpg"))
    return image[: image.shape[0] // 2 * 2, : image.shape[1] // 2 * 2]


def write_video(path: Path, frames: list[np.ndarray], fps: float = FPS) -> None:
    import cv2

    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for frame in frames:
        writer.write(frame)
    writer.release()


def still_frames(count: int, noise: float, seed: int = 0) -> list[np.ndarray]:
    """One photo, ``count`` times, with sensor noise: a still face."""
    rng = np.random.default_rng(seed)
    photo = london("london_001_neutral").astype(np.float64)
    return [np.clip(photo + rng.normal(0, noise, photo.shape), 0, 255).astype(np.uint8) for _ in range(count)]


def test_a_video_unpacks_into_photos_with_landmarks_smoothed_over_time(tmp_path):
    """Every frame becomes a lossless PNG with its landmark file beside it, and video.json keeps the
    frame rate; on a still face (one photo with noise, through a video codec) the 68 points jitter
    less than 0.3 px RMS about their mean (issue #32's goal)."""
    from stages.core.landmarks import read_landmarks
    from stages.video_capture import unpack

    write_video(tmp_path / "frames.mp4", still_frames(30, noise=3.0))
    paths = unpack(tmp_path / "frames.mp4", tmp_path / "out")
    assert [p.name for p in paths] == [f"f{k:04d}.png" for k in range(30)]
    info = json.loads((tmp_path / "out" / "video.json").read_text())
    assert (
        info["fps"] == FPS and info["frames"] == 30 and info["frames without a face (points filled in)"] == []
    )
    points = np.stack([read_landmarks(p.with_suffix(".landmarks.json"), dims=2).points for p in paths])
    jitter = np.sqrt(((points - points.mean(0)) ** 2).sum(2).mean())
    assert jitter <= 0.3, jitter
    # the points lie on the face: the eyes' outer corners some 70 px apart on this photo
    eyes = np.linalg.norm(points[:, 45] - points[:, 36], axis=1)
    assert (eyes > 40).all() and (eyes < 120).all(), eyes


def test_a_smoothed_track_keeps_a_fast_motion_and_fills_a_frame_without_a_face():
    """The one-euro filter, run both ways, calms a still point yet follows a jump within a few frames,
    keeps nine tenths of a blink's lids and follows a slow nod within half a pixel, and a frame without a
    face takes its neighbours' points."""
    from stages.video_capture import filled, smoothed

    rng = np.random.default_rng(1)
    track = np.zeros((40, 468, 2))
    track[:, 263, 0] = 70.0  # the eyes' outer corners 70 px apart: the speed's unit
    track[20:, 0, 1] = 10.0  # one point jumps 10 px at frame 20 and stays
    noisy = track + rng.normal(0, 0.3, track.shape)
    out = smoothed(noisy, FPS)
    assert np.abs(out[:15, 1:] - track[:15, 1:]).std() < 0.5 * 0.3
    assert abs(out[23, 0, 1] - 10.0) < 1.0 and abs(out[16, 0, 1]) < 1.0
    blink = np.zeros((40, 468, 2))
    blink[:, 263, 0] = 130.0  # a lid point goes 8 px down and back up within 8 frames, a third of a second
    blink[16:24, 0, 1] = [0, 3, 6, 8, 8, 6, 3, 0]
    assert smoothed(blink, FPS)[:, 0, 1].max() >= 0.9 * 8
    nod = np.zeros((100, 468, 2))
    nod[:, 263, 0] = 130.0  # a slow nod, 5 px at 0.5 Hz: slower than a blink, faster than the wander
    nod[:, 0, 1] = 5.0 * np.sin(np.pi * np.arange(100) / FPS)
    assert np.abs(smoothed(nod, FPS)[5:-5, 0, 1] - nod[5:-5, 0, 1]).max() < 0.5
    frames = [noisy[k] if k != 5 else None for k in range(10)]
    points, missing = filled(frames, Path("v.mp4"))
    assert missing == [5]
    np.testing.assert_allclose(points[5], (noisy[4] + noisy[6]) / 2)


def test_an_unreadable_video_is_named_before_any_job_and_by_the_stage(tmp_path):
    from stages.datasets.registry import ConfigError, folder_inputs
    from stages.video_capture import main

    capture = tmp_path / "captures" / "talk"
    capture.mkdir(parents=True)
    (tmp_path / "targets" / "someone").mkdir(parents=True)
    import cv2

    cv2.imwrite(str(capture / "neutral.png"), london("london_001_neutral"))
    cv2.imwrite(str(tmp_path / "targets" / "someone" / "neutral.png"), london("london_002_neutral"))
    (capture / "frames.mp4").write_bytes(b"not a video at all")
    with pytest.raises(ConfigError, match=r"frames\.mp4: not a video OpenCV can read"):
        folder_inputs(tmp_path / "captures", tmp_path / "targets", tmp_path / "results")
    assert main(["--video", str(capture / "frames.mp4"), "--out-dir", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in capture.iterdir()) == ["frames.mp4", "neutral.png"]  # nothing written


def test_a_video_is_checked_once_against_its_neutral_from_its_container(tmp_path, capsys):
    """The workflow's check_video: the neutral's size against the video's, from the container alone."""
    import cv2

    from stages.check_inputs import main

    capture = tmp_path / "talk"
    capture.mkdir()
    neutral = london("london_001_neutral")
    cv2.imwrite(str(capture / "neutral.png"), neutral)
    write_video(capture / "frames.mp4", [neutral] * 3)
    args = ["--neutral", str(capture / "neutral.png"), "--video", str(capture / "frames.mp4")]
    assert main([*args, "--out", str(tmp_path / "checked.json")]) == 0
    height, width = neutral.shape[:2]
    report = json.loads((tmp_path / "checked.json").read_text())
    assert report == {"kind": "photo", "width": width, "height": height, "frames": 3, "video": "frames.mp4"}
    cv2.imwrite(str(capture / "neutral.png"), neutral[:-20])  # a neutral cropped after the video was made
    assert main([*args, "--out", str(tmp_path / "refused.json")]) == 2
    said = capsys.readouterr().err
    assert "frames.mp4" in said and "a capture's photos must all have one size" in said, said
    assert f"{width} x {height - 20}" in said and not (tmp_path / "refused.json").exists()
    assert sorted(p.name for p in capture.iterdir()) == ["frames.mp4", "neutral.png"]


def test_a_frame_that_cannot_be_written_or_read_is_named(tmp_path, capsys, monkeypatch):
    """The frames' PNGs are written (video_capture) and read (animation_video) on threads beside the
    stage's own work: a frame that fails there is still the stage's error, naming the file, and nothing
    is left half written."""
    import cv2

    from stages import animation_video, video_capture

    write_video(tmp_path / "frames.mp4", still_frames(6, noise=0.0))
    out = tmp_path / "out"
    write = cv2.imwrite
    # frame 3's write fails as on a full disk (OpenCV says so by returning False)
    monkeypatch.setattr(cv2, "imwrite", lambda path, image: ".f0003." not in path and write(path, image))
    assert video_capture.main(["--video", str(tmp_path / "frames.mp4"), "--out-dir", str(out)]) == 2
    assert "f0003.png: OpenCV cannot write this frame" in capsys.readouterr().err
    assert not (out / "video.json").exists() and not (out / "f0003.png").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    monkeypatch.setattr(cv2, "imwrite", write)

    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(6):
        cv2.imwrite(str(frames / f"f{k:04d}.png"), still_frames(1, noise=0.0)[0])
    (frames / "f0004.png").write_bytes(b"not a picture")
    (tmp_path / "video.json").write_text(json.dumps({"fps": FPS}))
    argv = ["--frames-dir", str(frames), "--video-info", str(tmp_path / "video.json")]
    assert animation_video.main([*argv, "--out", str(tmp_path / "animation.mp4")]) == 2
    assert "f0004.png: not a" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert not (tmp_path / "animation.mp4").exists()


def test_a_video_capture_runs_through_the_workflow_into_an_animation_at_its_frame_rate(tmp_path):
    """A capture folder with neutral.png and frames.mp4: its frames are unpacked under the results (the
    capture folder is left alone), each result frame is a PNG, and animation.mp4 holds them all at the
    video's frame rate and size."""
    import cv2

    capture, target = tmp_path / "in" / "captures" / "talk", tmp_path / "in" / "targets" / "someone"
    capture.mkdir(parents=True)
    target.mkdir(parents=True)
    neutral, smile = london("london_001_neutral"), london("london_001_smile")
    cv2.imwrite(str(capture / "neutral.png"), neutral)
    cv2.imwrite(str(target / "neutral.png"), london("london_002_neutral"))
    steps = np.linspace(0.0, 1.0, 4)[:, None, None, None]
    write_video(
        capture / "frames.mp4", list(((1 - steps) * neutral + steps * smile).astype(np.uint8)), fps=12.0
    )
    config = ["inputs=folders", "captures_dir=in/captures", "targets_dir=in/targets", "pictures=false"]
    run = snakemake(tmp_path, config=config)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert sorted(p.name for p in capture.iterdir()) == ["frames.mp4", "neutral.png"]
    results = tmp_path / "results" / "talk"
    # checked once, as a video, not per chunk of the frames the workflow itself unpacked
    assert sorted(p.name for p in (results / "checks").iterdir()) == ["video.json"]
    assert sorted(p.name for p in (results / "video_frames").glob("*.png")) == [
        f"f{k:04d}.png" for k in range(4)
    ]
    frames = sorted((results / "someone" / "frames").glob("*.png"))
    assert [p.name for p in frames] == [f"f{k:04d}.png" for k in range(4)]
    # pictures: false leaves out the warped pictures, and keeps the landmarks the jobs used
    intermediates = results / "someone" / "intermediates"
    assert sorted(p.name for p in (intermediates / "landmarks").glob("f*.json")) == [
        f"f{k:04d}.json" for k in range(4)
    ]
    assert not list(intermediates.glob("*.png"))
    video = cv2.VideoCapture(str(results / "someone" / "animation.mp4"))
    assert video.get(cv2.CAP_PROP_FPS) == 12.0
    decoded = []
    while True:
        ok, image = video.read()
        if not ok:
            break
        decoded.append(image)
    video.release()
    first = cv2.imread(str(frames[0]))
    assert len(decoded) == 4 and decoded[0].shape == first.shape
    # MPEG-4 is lossy: the video's first frame is the result's first, within the codec's error
    assert np.abs(decoded[0].astype(float) - first.astype(float)).mean() < 4.0
    assert "animation.mp4" in run.stdout + run.stderr  # the run's summary lists it
