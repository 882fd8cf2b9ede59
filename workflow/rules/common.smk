# Configuration, input discovery and input functions shared by every rule.
import json
import sys
from pathlib import Path

from snakemake.utils import validate

# `--config demo=false` arrives as the text "false": read such words as booleans.
for _key in ("demo", "metrics", "pictures", "preview"):
    if isinstance(config.get(_key), str) and config[_key].lower() in ("true", "false", "yes", "no"):
        config[_key] = config[_key].lower() in ("true", "yes")

validate(config, "../schemas/config.schema.yaml")

ROOT = Path(workflow.basedir)
# Stage scripts run as `python -m stages.<stage>` with the `python` on PATH (the
# conda env with --use-conda); they are found in the installed package
# (pip install -e .) or, from the repository root, in ./stages.
sys.path.insert(0, str(ROOT))
CONDA_ENV = "../envs/stages.yaml"

from stages import ict_capture  # noqa: E402
from stages.job_resources import mesh_job, photo_job  # noqa: E402
from stages.synthetic_face import (  # noqa: E402
    DEMO_CAPTURE,
    DEMO_PHOTO_CAPTURE,
    DEMO_PHOTO_FRAMES,
    DEMO_PHOTO_TARGET,
    DEMO_TARGETS,
    demo_frame_names,
    photo_frame_names,
)

MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
CAPTURES_DIR = Path(config["captures_dir"])
TARGETS_DIR = Path(config["targets_dir"])
RESULTS = Path(config["results_dir"])
DEMO_FRAMES = 30


class ConfigError(Exception):
    pass


def is_photo(path):
    """2D inputs are photos; 3D inputs are meshes."""
    return Path(path).suffix.lower() in IMAGE_SUFFIXES


def demo_photo_references(with_landmarks=False):
    folder = TARGETS_DIR / DEMO_PHOTO_TARGET / "reference" / DEMO_PHOTO_CAPTURE
    names = photo_frame_names(DEMO_PHOTO_FRAMES)
    return [folder / f"{n}{e}" for n in names for e in ((".png", ".landmarks.json") if with_landmarks else (".png",))]


def built_references():
    """{(capture, target): [reference paths]} that built inputs come with: the demo's photos
    (stages/synthetic_face.py) or the ICT evaluation (stages/ict_evaluation.py)."""
    if config.get("demo"):
        return {(DEMO_PHOTO_CAPTURE, DEMO_PHOTO_TARGET): demo_photo_references()}
    if config.get("london_evaluation") and not (config.get("ict_evaluation") or config.get("ict_capture")):
        from stages import london_evaluation

        return london_evaluation.reference_paths(TARGETS_DIR, config["london_evaluation"]["people"])
    if not config.get("ict_evaluation") or config.get("ict_capture"):
        return {}
    from stages import ict_evaluation

    dirs = (CAPTURES_DIR, TARGETS_DIR)
    return {pair: [Path(p) for p in paths] for pair, paths in ict_evaluation.reference_paths(*dirs).items()}


def find_neutral(folder):
    suffixes = MESH_SUFFIXES + IMAGE_SUFFIXES
    found = [folder / f"neutral{s}" for s in suffixes if (folder / f"neutral{s}").is_file()]
    if len(found) > 1:
        raise ConfigError(f"{folder}: several neutral meshes ({', '.join(p.name for p in found)}); keep one")
    return found[0] if found else None


def built_inputs():
    """Captures and targets that rules of demo.smk write: the synthetic demo or the ICT capture."""
    if config.get("demo"):
        folder = CAPTURES_DIR / DEMO_CAPTURE
        frames = [folder / "frames" / f"{n}.obj" for n in demo_frame_names(DEMO_FRAMES)]
        targets = {t: TARGETS_DIR / t / f"neutral{s}" for t, s in DEMO_TARGETS.items()}
        photos = CAPTURES_DIR / DEMO_PHOTO_CAPTURE
        photo_frames = [photos / "frames" / f"{n}.png" for n in photo_frame_names(DEMO_PHOTO_FRAMES)]
        targets[DEMO_PHOTO_TARGET] = TARGETS_DIR / DEMO_PHOTO_TARGET / "neutral.png"
        captures = {DEMO_CAPTURE: (folder / "neutral.obj", frames), DEMO_PHOTO_CAPTURE: (photos / "neutral.png", photo_frames)}
        return captures, targets
    if config.get("ict_capture"):
        folder = CAPTURES_DIR / ict_capture.CAPTURE
        names = ict_capture.frame_names(config["ict_capture"].get("frames", 300))
        frames = [folder / "frames" / f"{n}.ply" for n in names]
        targets = {t: TARGETS_DIR / t / "neutral.obj" for t in ict_capture.TARGETS}
        return {ict_capture.CAPTURE: (folder / "neutral.obj", frames)}, targets
    if config.get("ict_evaluation"):
        from stages import ict_evaluation

        return ict_evaluation.capture_paths(CAPTURES_DIR), ict_evaluation.target_paths(TARGETS_DIR)
    if config.get("london_evaluation"):
        from stages import london_evaluation

        people = config["london_evaluation"]["people"]
        return london_evaluation.capture_paths(CAPTURES_DIR, people), london_evaluation.target_paths(TARGETS_DIR, people)
    return None, None


def built_with_landmarks():
    """Built inputs that come with their landmark files (the London Set's are detected instead)."""
    return bool(config.get("demo") or config.get("ict_capture") or config.get("ict_evaluation"))


def discover_captures():
    """{capture: (neutral path, [frame paths in time order])}."""
    built, _ = built_inputs()
    if built and not all(n.exists() and all(f.exists() for f in fs) for n, fs in built.values()):
        return built
    if not CAPTURES_DIR.is_dir():
        raise ConfigError(f"captures_dir {str(CAPTURES_DIR)!r} is not a folder")
    captures = {}
    for folder in sorted(p for p in CAPTURES_DIR.iterdir() if p.is_dir()):
        neutral = find_neutral(folder)
        if neutral is None:
            continue
        kinds = IMAGE_SUFFIXES if is_photo(neutral) else MESH_SUFFIXES
        frames = sorted(p for p in (folder / "frames").glob("*") if p.suffix.lower() in kinds)
        if not frames:
            what = "photos" if is_photo(neutral) else "meshes"
            raise ConfigError(f"{folder}: no frames (expected {what} in {folder / 'frames'})")
        captures[folder.name] = (neutral, frames)
    if not captures:
        raise ConfigError(f"captures_dir {str(CAPTURES_DIR)!r} holds no capture (a folder with neutral.<ext>)")
    return captures


def discover_targets():
    """{target: neutral path}."""
    _, built = built_inputs()
    if built and not all(p.exists() for p in built.values()):
        return built
    if not TARGETS_DIR.is_dir():
        raise ConfigError(f"targets_dir {str(TARGETS_DIR)!r} is not a folder")
    targets = {}
    for folder in sorted(p for p in TARGETS_DIR.iterdir() if p.is_dir()):
        neutral = find_neutral(folder)
        if neutral is not None:
            targets[folder.name] = neutral
    if not targets:
        raise ConfigError(f"targets_dir {str(TARGETS_DIR)!r} holds no target (a folder with neutral.<ext>)")
    return targets


def select_pairs(captures, targets):
    """The (capture, target) pairs; photos pair with photos, meshes with meshes."""
    if config.get("pairs", "all") == "all":
        return [(c, t) for c in captures for t in targets if is_photo(captures[c][0]) == is_photo(targets[t])]
    pairs = []
    for pair in config["pairs"]:
        if pair["capture"] not in captures:
            raise ConfigError(f"pairs: no capture {pair['capture']!r} in {str(CAPTURES_DIR)!r}")
        if pair["target"] not in targets:
            raise ConfigError(f"pairs: no target {pair['target']!r} in {str(TARGETS_DIR)!r}")
        if is_photo(captures[pair["capture"]][0]) != is_photo(targets[pair["target"]]):
            kinds = {True: "a 2D capture (photos)", False: "a 3D capture (meshes)"}
            raise ConfigError(
                f"pairs: {pair['capture']!r} is {kinds[is_photo(captures[pair['capture']][0])]} and "
                f"{pair['target']!r} is not of the same kind; photos pair with photos, meshes with meshes"
            )
        pairs.append((pair["capture"], pair["target"]))
    return pairs


METHODS_3D = ("vtc", "deformation_transfer", "expression_cloning")
METHODS_2D = ("vtc", "eri")


def methods():
    """The methods 3D pairs run and those 2D pairs run (config `method`: one or a list).

    Each pair runs the listed methods that fit its kind; a kind present that
    none of them fits is an error, so a typo never silently computes nothing.
    """
    listed = config.get("method", "vtc")
    listed = [listed] if isinstance(listed, str) else list(dict.fromkeys(listed))
    kinds = {is_photo(CAPTURES[c][0]) for c, _ in PAIRS}
    chosen = {False: [m for m in listed if m in METHODS_3D], True: [m for m in listed if m in METHODS_2D]}
    names = {False: ("meshes", METHODS_3D), True: ("photos", METHODS_2D)}
    for kind in kinds:
        if not chosen[kind]:
            what, fits = names[kind]
            raise ConfigError(f"method {', '.join(listed)}: none is for {what}; {what} take {', '.join(fits)}")
    return chosen[False], chosen[True]


def method_dir(method):
    """Where a method's results go inside a pair's folder: the paper's at the top, a baseline in its own folder."""
    return "" if method == "vtc" else f"{method}/"


try:
    CAPTURES = discover_captures()
    TARGETS = discover_targets()
    PAIRS = select_pairs(CAPTURES, TARGETS)
    METHODS_FOR_MESHES, METHODS_FOR_PHOTOS = methods()
except ConfigError as error:
    raise WorkflowError(f"configuration: {error}") from None


def pair_methods(capture, target):
    return METHODS_FOR_PHOTOS if is_photo(TARGETS[target]) else METHODS_FOR_MESHES


def chunks(capture):
    """The capture's frames in jobs of frames_per_job, in time order."""
    frames = CAPTURES[capture][1]
    size = config.get("frames_per_job", 25)
    return [frames[i : i + size] for i in range(0, len(frames), size)]


def landmarks_beside(mesh_path):
    return mesh_path.with_name("landmarks.json")


def landmark_files(paths):
    """Those landmark files that exist, or that built inputs will write (the others are detected)."""
    return [p for p in paths if p.is_file() or built_with_landmarks()]


def given_landmarks(mesh_path):
    """The landmarks.json beside a mesh as an input when there is one (else they are detected)."""
    return landmark_files([landmarks_beside(mesh_path)])


def pair_dir(capture, target):
    return RESULTS / capture / target


def pair_file(name):
    """A per-pair result path pattern: <results_dir>/<capture>/<target>/<name>."""
    return str(RESULTS / "{capture}" / "{target}" / name)


def result_suffix(target):
    """Frames are written like the target neutral, or as OBJ on the reduced source topology."""
    return TARGETS[target].suffix if config.get("output_topology", "target") == "target" else ".obj"


def references(capture, target):
    """The target folder's reference results for the capture's frames (README: references), or []."""
    built = built_references()
    if (capture, target) in built:
        return built[(capture, target)]
    folder = TARGETS[target].parent / "reference" / capture
    if not folder.is_dir():
        return []
    suffixes = IMAGE_SUFFIXES if is_photo(TARGETS[target]) else MESH_SUFFIXES
    found, missing = [], []
    for frame in CAPTURES[capture][1]:
        match = [folder / f"{frame.stem}{s}" for s in suffixes if (folder / f"{frame.stem}{s}").is_file()]
        (found if match else missing).append(match[0] if match else frame.stem)
    if missing:
        raise ConfigError(f"{folder}: no reference for frames {', '.join(missing[:5])}; give one per frame or none")
    return found


def picture_frames(capture):
    """Names of the capture's frames to picture (config `picture_frames`)."""
    names = [f.stem for f in CAPTURES[capture][1]]
    chosen = config.get("picture_frames", "auto")
    if chosen == "auto":  # a quarter, half and three quarters into the sequence
        return list(dict.fromkeys(names[min(len(names) - 1, len(names) * k // 4)] for k in (1, 2, 3)))
    return [n for n in chosen if n in names]


def evaluated(target):
    """Results are scored and pictured on the target's own mesh (output_topology: target) or photo."""
    return is_photo(TARGETS[target]) or config.get("output_topology", "target") == "target"


def all_results():
    """Every pair's frames and USD (3D) per method; its metrics and pictures; the evaluation table."""
    files = []
    for capture, target in PAIRS:
        out = pair_dir(capture, target)
        for method in pair_methods(capture, target):
            folder = out / method_dir(method)
            if is_photo(TARGETS[target]):
                files += [folder / "frames" / f"{f.stem}.png" for f in CAPTURES[capture][1]]
            else:
                files.append(folder / "animation.usdc")
                files += [folder / "frames" / f"{f.stem}{result_suffix(target)}" for f in CAPTURES[capture][1]]
            if config.get("metrics", True) and evaluated(target):
                files.append(folder / "metrics.json")
            if config.get("pictures", True) and evaluated(target) and not is_photo(TARGETS[target]):
                views = ("front", "three_quarter", "error") if references(capture, target) else ("front",)
                files += [folder / "pictures" / f"{f}_{v}.png" for f in picture_frames(capture) for v in views]
            if config.get("preview", False) and evaluated(target) and not is_photo(TARGETS[target]):
                files.append(folder / "preview.mp4")
        if config.get("pictures", True) and evaluated(target):
            files += [out / "sheets" / f"{name}.png" for name in picture_frames(capture)]
    if config.get("metrics", True) and any(evaluated(t) for _, t in PAIRS):
        files.append(RESULTS / "evaluation.md")
    return files


def source_neutral(wildcards):
    return CAPTURES[wildcards.capture][0]


def target_neutral(wildcards):
    return TARGETS[wildcards.target]


def rule_id(text):
    """A rule name made from a folder name (letters, digits and underscores)."""
    return "".join(ch if ch.isalnum() else "_" for ch in text)


def chunk_name(k):
    return f"chunk_{k:03d}"


def capture_checks(capture):
    """The check files of a capture's frame chunks (stages/check_inputs.py)."""
    return [RESULTS / capture / "checks" / f"{chunk_name(k)}.json" for k in range(len(chunks(capture)))]


def chunk_files(capture, target, method, folder, ending):
    """A method's per-chunk files of a pair (points/*.npz, timing/*.json)."""
    suffix = result_suffix(target)
    base = RESULTS / capture / target / method_dir(method) / folder
    return [base / f"{chunk_name(k)}{suffix}{ending}" for k in range(len(chunks(capture)))]


def usd_template(wildcards):
    if config.get("output_topology", "target") == "target":
        return TARGETS[wildcards.target]
    return RESULTS / wildcards.capture / wildcards.target / "topology" / "source_reduced.obj"


def photo_landmark_files(capture, chunk):
    """The landmark files beside a 2D capture's neutral and a chunk's frames that exist (or will)."""
    return landmark_files([landmarks_beside(CAPTURES[capture][0]), *(f.with_suffix(".landmarks.json") for f in chunk)])


# -- evaluation (evaluate.smk) ---------------------------------------------------------------------


def metrics_inputs_3d(capture, target, method, k):
    """What scoring chunk k of a 3D pair reads: its frames, their results and references."""
    first = sum(len(chunk) for chunk in chunks(capture)[:k])
    frames = chunks(capture)[k]
    refs = references(capture, target)
    return {
        "source": CAPTURES[capture][0],
        "frames": frames,
        "source_landmarks": pair_dir(capture, target) / "landmarks" / "source.json",
        "target": TARGETS[target],
        "target_landmarks": pair_dir(capture, target) / "landmarks" / "target.json",
        "points": chunk_files(capture, target, method, "points", ".npz")[k],
        "references": refs[first : first + len(frames)] if refs else [],
    }


def chunks_holding(capture, names):
    """Indices of the capture's chunks that hold any of the named frames."""
    return [k for k, chunk in enumerate(chunks(capture)) if any(f.stem in names for f in chunk)]


def photo_results(capture, target, method):
    return [pair_dir(capture, target) / method_dir(method) / "frames" / f"{f.stem}.png" for f in CAPTURES[capture][1]]


def used_target_landmarks_2d(capture, target, method):
    return pair_dir(capture, target) / method_dir(method) / "intermediates" / "landmarks" / f"{chunk_name(0)}_target.json"


def labels(capture, target, method):
    return {"pair": f"{capture} onto {target}", "method": method}



# On a cluster these run on the submitting host: they take seconds.
localrules:
    all,
    check_target,
    align,
    cylindrical_source,
    cylindrical_target,
    topology,


wildcard_constraints:
    capture=r"[^/]+",
    target=r"[^/]+",
    suffix=r"\.[A-Za-z0-9]+",
