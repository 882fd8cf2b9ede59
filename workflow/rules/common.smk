# Configuration, input discovery and input functions shared by every rule.
import sys
from pathlib import Path

from snakemake.utils import validate

# `--config demo=false` arrives as the text "false": read such words as booleans.
for _key in ("demo",):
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
    return None, None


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
            raise ConfigError(f"{folder}: no frames (expected meshes in {folder / 'frames'})")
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
    """The method for 3D pairs and for 2D pairs; one that fits neither kind present is an error."""
    method = config.get("method", "vtc")
    kinds = {is_photo(CAPTURES[c][0]) for c, _ in PAIRS}
    if False in kinds and method not in METHODS_3D:
        raise ConfigError(f"method {method!r} is for photos; 3D pairs take one of {', '.join(METHODS_3D)}")
    if True in kinds and method not in METHODS_2D:
        raise ConfigError(f"method {method!r} is for meshes; 2D pairs take one of {', '.join(METHODS_2D)}")
    return method, method


try:
    CAPTURES = discover_captures()
    TARGETS = discover_targets()
    PAIRS = select_pairs(CAPTURES, TARGETS)
    METHOD_3D, METHOD_2D = methods()
except ConfigError as error:
    raise WorkflowError(f"configuration: {error}") from None


def chunks(capture):
    """The capture's frames in jobs of frames_per_job, in time order."""
    frames = CAPTURES[capture][1]
    size = config.get("frames_per_job", 25)
    return [frames[i : i + size] for i in range(0, len(frames), size)]


def landmarks_beside(mesh_path):
    return mesh_path.with_name("landmarks.json")


def given_landmarks(mesh_path):
    """The landmarks.json beside a mesh as an input when there is one (else they are detected)."""
    path = landmarks_beside(mesh_path)
    return [path] if path.is_file() or built_inputs()[0] else []


def pair_dir(capture, target):
    return RESULTS / capture / target


def pair_file(name):
    """A per-pair result path pattern: <results_dir>/<capture>/<target>/<name>."""
    return str(RESULTS / "{capture}" / "{target}" / name)


def result_suffix(target):
    """Frames are written like the target neutral, or as OBJ on the reduced source topology."""
    return TARGETS[target].suffix if config.get("output_topology", "target") == "target" else ".obj"


def all_results():
    files = []
    for capture, target in PAIRS:
        out = pair_dir(capture, target)
        if is_photo(TARGETS[target]):
            files += [out / "frames" / f"{f.stem}.png" for f in CAPTURES[capture][1]]
            continue
        files.append(out / "animation.usdc")
        files += [out / "frames" / f"{f.stem}{result_suffix(target)}" for f in CAPTURES[capture][1]]
    return files


def source_neutral(wildcards):
    return CAPTURES[wildcards.capture][0]


def target_neutral(wildcards):
    return TARGETS[wildcards.target]


def chunk_name(k):
    return f"chunk_{k:03d}"


def capture_checks(capture):
    """The check files of a capture's frame chunks (stages/check_inputs.py)."""
    return [RESULTS / capture / "checks" / f"{chunk_name(k)}.json" for k in range(len(chunks(capture)))]


def pair_points(wildcards):
    suffix = result_suffix(wildcards.target)
    base = RESULTS / wildcards.capture / wildcards.target / "points"
    return [base / f"{chunk_name(k)}{suffix}.npz" for k in range(len(chunks(wildcards.capture)))]


def usd_template(wildcards):
    if config.get("output_topology", "target") == "target":
        return TARGETS[wildcards.target]
    return RESULTS / wildcards.capture / wildcards.target / "topology" / "source_reduced.obj"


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
