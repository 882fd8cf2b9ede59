"""Where a run's inputs come from: the one place that knows every source of captures and targets.

The configuration key ``inputs`` picks one::

    folders            the user's captures_dir and targets_dir: read, never written
    demo               the real-face demo from the shipped sample (sample_demo.py): built into demo/
    ict_capture        a 300-frame ICT FaceKit performance (ict_capture.py): ict/
    ict_evaluation     the ICT FaceKit evaluation set, references too (ict_evaluation.py): evaluation/
    london_evaluation  the London Set photos, references too (london.py): london/
    ict_photos         ICT FaceKit heads rendered as photos, a known answer across people (ict_photos.py)

A built set is written by one command (the workflow's ``build_inputs`` rule)
into a folder of its own, relative to the working directory; ``captures_dir``
and ``targets_dir`` belong to ``folders`` alone, so a built set never lands in a
user's folder. Adding a dataset means one entry in ``DATASETS``.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from stages.core.mesh_io import MeshError
from stages.core.usd_io import sample_names, time_samples
from stages.core.video import VIDEO_SUFFIXES, VideoError, frame_names, video_info
from stages.datasets import ict_capture, ict_evaluation, ict_photos, london, sample_demo

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl", ".usd", ".usda", ".usdc")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
DEMO_FRAMES = 30


class ConfigError(Exception):
    """A configuration that cannot run; the message says which key to change."""


def is_photo(path: Path) -> bool:
    """2D inputs are photos; 3D inputs are meshes."""
    return Path(path).suffix.lower() in IMAGE_SUFFIXES


@dataclass
class Inputs:
    """A run's captures and targets, their reference results, and what builds them (if anything)."""

    captures: dict[str, tuple[Path, list[Path]]]  # capture: (neutral, frames in time order; may be [])
    targets: dict[str, Path]  # target: neutral
    # (capture, target): a reference per frame; (capture, target, "shapes"): one per shape
    built_references: dict[tuple, list[Path]] = field(default_factory=dict)
    built: list[Path] = field(default_factory=list)  # every file the build command writes
    command: str | None = None  # the shell command that writes them
    shapes: dict[str, list[Path]] = field(default_factory=dict)  # capture: its shape set, by name
    usd_captures: dict[str, Path] = field(default_factory=dict)  # capture: its frames.usd (unpacked)
    video_captures: dict[str, Path] = field(default_factory=dict)  # capture: its frames.mp4 (unpacked)

    def exists_or_built(self, paths: list[Path]) -> list[Path]:
        """Those of ``paths`` (optional inputs, such as landmark files) that exist or will be built."""
        built = set(self.built)
        return [p for p in paths if p in built or p.is_file()]

    def references(self, capture: str, target: str) -> list[Path]:
        """The target's known answer for each of the capture's frames, or [] (README: references)."""
        if self.command is not None:
            return self.built_references.get((capture, target), [])
        return self.references_in(self.targets[target].parent / "reference" / capture, capture, target)

    def shape_references(self, capture: str, target: str) -> list[Path]:
        """The target's known answer for each of the capture's shapes (reference/<capture>/shapes/), or []."""
        if self.command is not None:
            return self.built_references.get((capture, target, "shapes"), [])
        folder = self.targets[target].parent / "reference" / capture / "shapes"
        return self.references_in(folder, capture, target, self.shapes.get(capture, []))

    def references_in(self, folder: Path, capture: str, target: str, poses: list[Path] | None = None):
        """One file in ``folder`` per frame (or per pose given), named like it; [] where there is none."""
        if not folder.is_dir():
            return []
        suffixes = IMAGE_SUFFIXES if is_photo(self.targets[target]) else MESH_SUFFIXES
        found, missing = [], []
        for frame in self.captures[capture][1] if poses is None else poses:
            match = [folder / f"{frame.stem}{s}" for s in suffixes if (folder / f"{frame.stem}{s}").is_file()]
            (found if match else missing).append(match[0] if match else frame.stem)
        if missing:
            raise ConfigError(
                f"{folder}: no reference for frames {', '.join(missing[:5])}; give one per frame or none"
            )
        return found


# -- the user's folders ----------------------------------------------------------------------------


def find_neutral(folder: Path) -> Path | None:
    found = [
        folder / f"neutral{s}" for s in MESH_SUFFIXES + IMAGE_SUFFIXES if (folder / f"neutral{s}").is_file()
    ]
    if len(found) > 1:
        raise ConfigError(f"{folder}: several neutral meshes ({', '.join(p.name for p in found)}); keep one")
    return found[0] if found else None


def folder_inputs(captures_dir: Path, targets_dir: Path, results_dir: Path = Path("results")) -> Inputs:
    """Every ``<captures_dir>/<capture>/`` with a neutral and frames (a ``frames/`` folder or one
    ``frames.usd``; a photo capture's: a ``frames/`` folder or one ``frames.mp4``) or shapes; every
    ``<targets_dir>/<target>/``. A USD capture's frames are unpacked into
    ``<results_dir>/<capture>/usd_frames/`` (stages/usd_capture.py), a video's into ``video_frames/``
    (stages/video_capture.py)."""
    if not captures_dir.is_dir():
        raise ConfigError(f"captures_dir {str(captures_dir)!r} is not a folder")
    captures, shapes, usd_captures, video_captures = {}, {}, {}, {}
    for folder in sorted(p for p in captures_dir.iterdir() if p.is_dir()):
        neutral = find_neutral(folder)
        if neutral is None:
            continue
        kinds = IMAGE_SUFFIXES if is_photo(neutral) else MESH_SUFFIXES
        frames = sorted(p for p in (folder / "frames").glob("*") if p.suffix.lower() in kinds)
        packed = usd_capture(folder) if not is_photo(neutral) else video_capture(folder)  # one file of frames
        if packed is not None and frames:
            raise ConfigError(f"{folder}: frames both in {packed.name} and in frames/; keep one")
        if packed is not None and not is_photo(neutral):
            usd_captures[folder.name] = packed
            frames = [results_dir / folder.name / "usd_frames" / f"{n}.ply" for n in usd_frame_names(packed)]
        elif packed is not None:
            video_captures[folder.name] = packed
            frames = [
                results_dir / folder.name / "video_frames" / f"{n}.png" for n in video_frame_names(packed)
            ]
        shape_set = shape_files(folder) if not is_photo(neutral) else []
        if not frames and not shape_set:
            what = "photos" if is_photo(neutral) else "meshes"
            also = (
                f", or one video {folder / 'frames.mp4'}"
                if is_photo(neutral)
                else f", or a shape set in {folder / 'shapes'}"
            )
            raise ConfigError(f"{folder}: no frames (expected {what} in {folder / 'frames'}{also})")
        captures[folder.name] = (neutral, frames)
        if shape_set:
            shapes[folder.name] = shape_set
    if not captures:
        raise ConfigError(
            f"captures_dir {str(captures_dir)!r} holds no capture (a folder with neutral.<ext>)"
        )
    if not targets_dir.is_dir():
        raise ConfigError(f"targets_dir {str(targets_dir)!r} is not a folder")
    targets = {}
    for folder in sorted(p for p in targets_dir.iterdir() if p.is_dir()):
        neutral = find_neutral(folder)
        if neutral is not None:
            targets[folder.name] = neutral
    if not targets:
        raise ConfigError(f"targets_dir {str(targets_dir)!r} holds no target (a folder with neutral.<ext>)")
    return Inputs(captures, targets, shapes=shapes, usd_captures=usd_captures, video_captures=video_captures)


def usd_capture(folder: Path) -> Path | None:
    """A capture's ``frames.usd`` (``.usda``, ``.usdc``), if it has one."""
    found = [folder / f"frames{s}" for s in (".usd", ".usda", ".usdc") if (folder / f"frames{s}").is_file()]
    if len(found) > 1:
        raise ConfigError(f"{folder}: several USD captures ({', '.join(p.name for p in found)}); keep one")
    return found[0] if found else None


def usd_frame_names(path: Path) -> list[str]:
    try:
        return sample_names(len(time_samples(path)))
    except MeshError as error:
        raise ConfigError(str(error)) from None


def video_capture(folder: Path) -> Path | None:
    """A photo capture's ``frames.mp4`` (or another suffix OpenCV reads), if it has one."""
    found = [folder / f"frames{s}" for s in VIDEO_SUFFIXES if (folder / f"frames{s}").is_file()]
    if len(found) > 1:
        raise ConfigError(f"{folder}: several videos ({', '.join(p.name for p in found)}); keep one")
    return found[0] if found else None


def video_frame_names(path: Path) -> list[str]:
    try:
        return frame_names(video_info(path)["frames"])
    except VideoError as error:
        raise ConfigError(str(error)) from None


def shape_files(folder: Path) -> list[Path]:
    """A capture's ``shapes/<name>.<ext>``, by name; two files of one name are an error."""
    found = sorted(p for p in (folder / "shapes").glob("*") if p.suffix.lower() in MESH_SUFFIXES)
    stems = [p.stem for p in found]
    twice = sorted({s for s in stems if stems.count(s) > 1})
    if twice:
        files = ", ".join(p.name for p in found if p.stem == twice[0])
        raise ConfigError(
            f"{folder / 'shapes'}: several files for the shape {twice[0]!r} ({files}); keep one"
        )
    return found


# -- built sets ------------------------------------------------------------------------------------


def beside(path: Path, name: str = "landmarks.json") -> Path:
    return path.with_name(name)


def written(
    captures: dict, targets: dict, references: dict, landmarks: bool = True, shapes: dict | None = None
) -> list[Path]:
    """Every neutral, frame, shape and reference a builder writes, and each neutral's landmarks.json."""
    neutrals = [n for n, _ in captures.values()] + list(targets.values())
    files = [p for n in neutrals for p in ((n, beside(n)) if landmarks else (n,))]
    files += [f for _, frames in captures.values() for f in frames]
    files += [f for paths in (shapes or {}).values() for f in paths]
    return files + [p for paths in references.values() for p in paths]


def demo_inputs(config: dict, captures: Path, targets: Path) -> Inputs:
    """The real-face demo from the shipped sample (sample_demo.py)."""
    meshes = captures / sample_demo.CAPTURE
    photos = sample_demo.photo_paths(captures, targets)
    capture_set = {
        sample_demo.CAPTURE: (
            meshes / "neutral.obj",
            [meshes / "frames" / f"{n}.ply" for n in sample_demo.frame_names(DEMO_FRAMES)],
        ),
        sample_demo.PHOTO_CAPTURE: (photos["capture"], [photos["frame"]]),
    }
    shape_set = {sample_demo.CAPTURE: [meshes / "shapes" / f"{n}.ply" for n in sample_demo.shape_names()]}
    target_set = {t: targets / t / f"neutral{s}" for t, s in sample_demo.TARGETS.items()}
    target_set[sample_demo.PHOTO_TARGET] = photos["target"]
    photo_pair = (sample_demo.PHOTO_CAPTURE, sample_demo.PHOTO_TARGET)
    built = written(
        capture_set, target_set, {photo_pair: [photos["reference"]]}, landmarks=False, shapes=shape_set
    )
    built += [
        beside(n)
        for n in (capture_set[sample_demo.CAPTURE][0], *(target_set[t] for t in sample_demo.TARGETS))
    ]
    command = ["python", "-m", "stages.datasets.sample_demo", "--captures-dir", str(captures)]
    command += ["--targets-dir", str(targets), "--frames", str(DEMO_FRAMES)]
    return Inputs(
        capture_set, target_set, {photo_pair: [photos["reference"]]}, built, shlex.join(command), shape_set
    )


def model_folder(config: dict, key: str, inputs: str, what: str) -> str:
    if not config.get(key):
        raise ConfigError(f"inputs: {inputs} needs {key}: {what}")
    return str(config[key])


def ict_capture_inputs(config: dict, captures: Path, targets: Path) -> Inputs:
    ict = model_folder(
        config, "ict_facekit_dir", "ict_capture", "the ICT FaceKit folder (holding FaceXModel/)"
    )
    folder = captures / ict_capture.CAPTURE
    names = ict_capture.frame_names(config["ict_capture_frames"])
    capture_set = {
        ict_capture.CAPTURE: (folder / "neutral.obj", [folder / "frames" / f"{n}.ply" for n in names])
    }
    try:
        shape_names = ict_capture.shape_names(ict)
    except FileNotFoundError as error:
        raise ConfigError(f"ict_facekit_dir: {error}") from None
    shape_set = {ict_capture.CAPTURE: [folder / "shapes" / f"{n}.ply" for n in shape_names]}
    target_set = {t: targets / t / "neutral.obj" for t in ict_capture.TARGETS}
    built = written(capture_set, target_set, {}, shapes=shape_set)
    command = ["python", "-m", "stages.datasets.ict_capture", "--ict", ict, "--captures-dir", str(captures)]
    command += ["--targets-dir", str(targets), "--frames", str(config["ict_capture_frames"])]
    return Inputs(capture_set, target_set, {}, built, shlex.join(command), shape_set)


def ict_evaluation_inputs(config: dict, captures: Path, targets: Path) -> Inputs:
    what = "the ICT FaceKit folder (holding FaceXModel/)"
    ict = model_folder(config, "ict_facekit_dir", "ict_evaluation", what)
    capture_set = ict_evaluation.capture_paths(captures)
    target_set = ict_evaluation.target_paths(targets)
    references = ict_evaluation.reference_paths(captures, targets)
    built = written(capture_set, target_set, references)
    command = ["python", "-m", "stages.datasets.ict_evaluation", "--ict", ict]
    command += ["--captures-dir", str(captures), "--targets-dir", str(targets)]
    return Inputs(capture_set, target_set, references, built, shlex.join(command))


def london_inputs(config: dict, captures: Path, targets: Path) -> Inputs:
    what = "the Face Research Lab London Set folder (holding neutral_front/)"
    folder = model_folder(config, "london_set_dir", "london_evaluation", what)
    people = [str(p) for p in config["london_people"]]
    capture_set = london.capture_paths(captures, people)
    target_set = london.target_paths(targets, people)
    references = london.reference_paths(targets, people)
    built = written(capture_set, target_set, references, landmarks=False)  # landmarks: detected
    command = ["python", "-m", "stages.datasets.london", "--london", folder, "--people", *people]
    command += ["--captures-dir", str(captures), "--targets-dir", str(targets)]
    return Inputs(capture_set, target_set, references, built, shlex.join(command))


def ict_photos_inputs(config: dict, captures: Path, targets: Path) -> Inputs:
    what = "the ICT FaceKit folder (holding FaceXModel/)"
    ict = model_folder(config, "ict_facekit_dir", "ict_photos", what)
    capture_set = ict_photos.capture_paths(captures)
    target_set = ict_photos.target_paths(targets)
    references = ict_photos.reference_paths(targets)
    built = written(capture_set, target_set, references, landmarks=False)
    built += ict_photos.landmark_paths(captures, targets)  # exact, beside every photo
    command = ["python", "-m", "stages.datasets.ict_photos", "--ict", ict]
    command += ["--captures-dir", str(captures), "--targets-dir", str(targets)]
    return Inputs(capture_set, target_set, references, built, shlex.join(command))


@dataclass(frozen=True)
class Dataset:
    folder: str  # where it is built, relative to the working directory
    inputs: Callable[[dict, Path, Path], Inputs]  # (config, captures folder, targets folder)


DATASETS = {
    "demo": Dataset("demo", demo_inputs),
    "ict_capture": Dataset("ict", ict_capture_inputs),
    "ict_evaluation": Dataset("evaluation", ict_evaluation_inputs),
    "london_evaluation": Dataset("london", london_inputs),
    "ict_photos": Dataset("ict_photos", ict_photos_inputs),
}


def resolve_inputs(config: dict) -> Inputs:
    """The inputs the configuration asks for (config validated, defaults filled in)."""
    source = config["inputs"]
    given = [key for key in ("captures_dir", "targets_dir") if config.get(key)]
    if source == "folders":
        missing = [key for key in ("captures_dir", "targets_dir") if key not in given]
        if missing:
            raise ConfigError(f"inputs: folders needs {' and '.join(missing)} (your captures and characters)")
        folders = Path(config["captures_dir"]), Path(config["targets_dir"])
        return folder_inputs(*folders, Path(config["results_dir"]))
    if given:
        raise ConfigError(
            f"{' and '.join(given)} are read only with inputs: folders (inputs: {source} builds its own "
            f"into {DATASETS[source].folder}/); add inputs=folders to use your folders"
        )
    folder = Path(DATASETS[source].folder)
    return DATASETS[source].inputs(config, folder / "captures", folder / "targets")
