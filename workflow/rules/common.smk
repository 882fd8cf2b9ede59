# Configuration, inputs, result paths and the input functions every rule uses.
#
# Rules have fixed names; what varies is a wildcard in their paths:
#   {capture} {target}  a capture folder and a target folder
#   {method_dir}        where a method writes inside a pair's folder: "" for the paper's VTC,
#                       "<method>/" for a baseline
#   {chunk}             a job's frames (chunk_000, chunk_001, ...: frames_per_job each, in time order)
#   {frame}             a frame's file name without its suffix; {suffix} a result's file suffix
import json
import re
import shlex
import sys
from pathlib import Path

from snakemake.utils import validate

# `--config metrics=false` arrives as the text "false": read such words as booleans.
for _key in ("metrics", "pictures", "preview", "rig_usda"):
    if _key in config and str(config[_key]).lower() in ("true", "false", "yes", "no"):
        config[_key] = str(config[_key]).lower() in ("true", "yes")

# The schema checks every key and fills in the defaults, which live there alone.
validate(config, "../schemas/config.schema.yaml", set_default=True)

ROOT = Path(workflow.basedir)
# Stage scripts run as `python -m stages.<stage>` with the `python` on PATH (the
# conda env with --use-conda); they are found in the installed package
# (pip install -e .) or, from the repository root, in ./stages.
sys.path.insert(0, str(ROOT))
CONDA_ENV = "../envs/stages.yaml"
REPORT = "../report"

from stages.core.job_resources import mesh_job, photo_job  # noqa: E402
from stages.core.mesh_io import USD_SUFFIXES, frame_suffix  # noqa: E402
from stages.core.snakemake_exit import exit_without_teardown, exit_without_waiting_for_timers  # noqa: E402
from stages.datasets.registry import ConfigError, is_photo, resolve_inputs  # noqa: E402

# a finished run exits at once, not a second later (the job rate limiter's timers) nor after the
# interpreter's teardown: the module says why
exit_without_waiting_for_timers()
exit_without_teardown()

RESULTS = Path(config["results_dir"])
# pictures and scores kept by the content of what made them (stages/core/output_cache.py): an edited
# frame's job reruns everything that reads its folder, which then redraws and rescores that frame alone
OUTPUT_CACHE = RESULTS / ".cache"
METHODS_3D = ("vtc", "deformation_transfer", "expression_cloning")
METHODS_2D = ("vtc", "eri")


def select_pairs(captures, targets):
    """The (capture, target) pairs; photos pair with photos, meshes with meshes."""
    if config["pairs"] == "all":
        kind = {True: "photos", False: "meshes"}
        for capture, (neutral, _) in captures.items():
            if not any(is_photo(neutral) == is_photo(t) for t in targets.values()):
                listed = ", ".join(f"{t} ({kind[is_photo(n)]})" for t, n in targets.items())
                raise ConfigError(
                    f"capture {capture!r} holds {kind[is_photo(neutral)]} but no target does: the targets "
                    f"are {listed}; photos pair with photos, meshes with meshes"
                )
        return [(c, t) for c in captures for t in targets if is_photo(captures[c][0]) == is_photo(targets[t])]
    pairs = []
    for pair in config["pairs"]:
        if pair["capture"] not in captures:
            raise ConfigError(f"pairs: no capture {pair['capture']!r} among {', '.join(captures)}")
        if pair["target"] not in targets:
            raise ConfigError(f"pairs: no target {pair['target']!r} among {', '.join(targets)}")
        if is_photo(captures[pair["capture"]][0]) != is_photo(targets[pair["target"]]):
            kinds = {True: "a 2D capture (photos)", False: "a 3D capture (meshes)"}
            raise ConfigError(
                f"pairs: {pair['capture']!r} is {kinds[is_photo(captures[pair['capture']][0])]} and "
                f"{pair['target']!r} is not of the same kind; photos pair with photos, meshes with meshes"
            )
        pairs.append((pair["capture"], pair["target"]))
    return pairs


TARGETS_FOLDER = "targets"  # <results_dir>/targets/<target>/: what each target's pairs share
# The results' own folders beside the capture folders and inside each capture's folder, beside its
# pairs: a capture or target of one of these names would write into them.
RESERVED_NAMES = {
    "capture": {TARGETS_FOLDER, "logs"},
    "target": {"checks", "logs", "cylindrical", "usd_frames", "video_frames"},
}


def check_folder_names(captures, targets):
    """Refuse a capture or target named like a folder the results keep for themselves."""
    for kind, names in (("capture", captures), ("target", targets)):
        for name in names:
            if name in RESERVED_NAMES[kind]:
                where = "<results_dir>/" if kind == "capture" else "<results_dir>/<capture>/"
                raise ConfigError(
                    f"{kind} {name!r}: {where}{name}/ holds the results' own files; rename that {kind} folder"
                )


def select_methods(pairs):
    """The methods 3D pairs run and those 2D pairs run (config `method`: one or a list).

    Each pair runs the listed methods that fit its kind; a kind present that
    none of them fits is an error, so a typo never silently computes nothing.
    """
    listed = config["method"]
    listed = [listed] if isinstance(listed, str) else list(dict.fromkeys(listed))
    kinds = {is_photo(CAPTURES[c][0]) for c, _ in pairs}
    chosen = {False: [m for m in listed if m in METHODS_3D], True: [m for m in listed if m in METHODS_2D]}
    names = {False: ("meshes", METHODS_3D), True: ("photos", METHODS_2D)}
    for kind in kinds:
        if not chosen[kind]:
            what, fits = names[kind]
            raise ConfigError(f"method {', '.join(listed)}: none is for {what}; {what} take {', '.join(fits)}")
    return chosen[False], chosen[True]


try:
    INPUTS = resolve_inputs(config)
    CAPTURES, TARGETS, SHAPES = INPUTS.captures, INPUTS.targets, INPUTS.shapes
    check_folder_names(CAPTURES, TARGETS)
    PAIRS = select_pairs(CAPTURES, TARGETS)
    METHODS_FOR_MESHES, METHODS_FOR_PHOTOS = select_methods(PAIRS)
except ConfigError as error:
    raise WorkflowError(f"configuration: {error}") from None


def method_dir(method):
    """Where a method's results go inside a pair's folder: the paper's at the top, a baseline in its own folder."""
    return "" if method == "vtc" else f"{method}/"


METHOD_OF_DIR = {method_dir(m): m for m in METHODS_3D + METHODS_2D}


def names_pattern(names):
    """A wildcard constraint matching exactly these names (folder names, escaped); none: nothing."""
    return "|".join(re.escape(n) for n in names) or "(?!)"


# a capture's rig is made with its correction where it has frames (rig.smk)
CAPTURES_WITH_FRAMES = names_pattern(c for c, (_, frames) in CAPTURES.items() if frames)
SHAPE_SETS_ALONE = names_pattern(c for c, (_, frames) in CAPTURES.items() if not frames)


# -- result paths: every path is spelt once, here ---------------------------------------------------


def pair_file(name):
    """<results_dir>/<capture>/<target>/<name>, as a pattern."""
    return str(RESULTS / "{capture}" / "{target}" / name)


def method_file(name):
    """<results_dir>/<capture>/<target>/<method's folder><name>, as a pattern."""
    return f"{RESULTS}/{{capture}}/{{target}}/{{method_dir}}{name}"


def capture_file(name):
    """<results_dir>/<capture>/<name>, as a pattern: what depends on the capture alone (its checks,
    landmarks, parts and cylinder), beside its pairs' folders."""
    return str(RESULTS / "{capture}" / name)


def target_file(name):
    """<results_dir>/targets/<target>/<name>, as a pattern: what depends on the target alone (its
    check, landmarks and parts), made once however many captures it is paired with."""
    return str(RESULTS / TARGETS_FOLDER / "{target}" / name)


def at(pattern, **wildcards):
    """A pattern's path for these wildcard values."""
    return Path(pattern.format(**wildcards))


# -- inputs ---------------------------------------------------------------------------------------


def pair_methods(capture, target):
    return METHODS_FOR_PHOTOS if is_photo(TARGETS[target]) else METHODS_FOR_MESHES


def chunk_name(k):
    return f"chunk_{k:03d}"


SHAPES_CHUNK = "shapes"  # a capture's shape set is one job, like a chunk of frames: one factorization


def chunks(capture):
    """{chunk name: its frames}: the capture's frames in jobs of frames_per_job, in time order."""
    frames = CAPTURES[capture][1]
    size = config["frames_per_job"]
    return {chunk_name(k // size): frames[k : k + size] for k in range(0, len(frames), size)}


def chunk_of(capture, frame):
    """The name of the chunk that holds the named frame."""
    return next(name for name, frames in chunks(capture).items() if any(f.stem == frame for f in frames))


def chunk_frames(w):
    """A job's frames, or for the shapes chunk the capture's shapes."""
    return SHAPES[w.capture] if w.chunk == SHAPES_CHUNK else frame_files(w.capture, chunks(w.capture)[w.chunk])


def frame_files(capture, frames):
    """Frames as a job's inputs: a USD capture's or a video's are unpacked first (their checkpoints)."""
    if capture in INPUTS.usd_captures:
        checkpoints.usd_capture.get(capture=capture)
    if capture in INPUTS.video_captures:
        checkpoints.video_capture.get(capture=capture)
    return frames


def capture_chunks(capture):
    """Every job of a 3D capture: its chunks of frames, then its shape set if it has one."""
    return list(chunks(capture)) + ([SHAPES_CHUNK] if capture in SHAPES else [])


def source_neutral(w):
    return CAPTURES[w.capture][0]


def target_neutral(w):
    return TARGETS[w.target]


def landmarks_beside(path):
    return path.with_name("landmarks.json")


def given_jaw(w):
    """A capture's jaw.json beside its neutral when there is one: its jaw's motion per frame (README)."""
    return INPUTS.exists_or_built([source_neutral(w).parent / "jaw.json"])


def jaw_option(w, input):
    """The transfer's --source-jaw where the capture gives its jaw."""
    return f"--source-jaw {shlex.quote(str(input.jaw))}" if input.jaw else ""


def given_landmarks(path):
    """The landmarks.json beside a neutral as an input when there is one (else they are detected)."""
    return INPUTS.exists_or_built([landmarks_beside(path)])


def photo_landmark_files(capture, frames):
    """The landmark files beside a 2D capture's neutral and these frames that exist (or will)."""
    paths = [landmarks_beside(CAPTURES[capture][0]), *(f.with_suffix(".landmarks.json") for f in frames)]
    return INPUTS.exists_or_built(paths)


def result_suffix(target):
    """Frames are written like the target neutral (photos as PNG), or as OBJ on the reduced source topology."""
    if is_photo(TARGETS[target]):
        return ".png"
    return frame_suffix(TARGETS[target]) if config["output_topology"] == "target" else ".obj"


def references(capture, target):
    try:
        return INPUTS.references(capture, target)
    except ConfigError as error:
        raise WorkflowError(f"configuration: {error}") from None


def picture_frames(capture):
    """Names of the capture's frames to picture (config `picture_frames`)."""
    names = [f.stem for f in CAPTURES[capture][1]]
    chosen = config["picture_frames"]
    if chosen == "auto":  # a quarter, half and three quarters into the sequence
        return list(dict.fromkeys(names[min(len(names) - 1, len(names) * k // 4)] for k in (1, 2, 3)))
    return [n for n in chosen if n in names]


def evaluated(target):
    """Results are scored and pictured on the target's own mesh (output_topology: target) or photo."""
    return is_photo(TARGETS[target]) or config["output_topology"] == "target"


# Mesh results are scored, each transfer job scoring its own frames (transfer.smk).
SCORED_MESHES = config["metrics"] and config["output_topology"] == "target"


def labels(w):
    return {"pair": f"{w.capture} onto {w.target}", "method": METHOD_OF_DIR[w.method_dir]}



# -- the correspondence rules' inputs (correspondence.smk) ----------------------------------


def frames_checked(capture, chunk):
    """The check a job of a capture's frames waits for: its chunk's, or a video capture's one check."""
    if capture in INPUTS.video_captures:
        return at(rules.check_video.output[0], capture=capture)
    return at(rules.check_frames.output[0], capture=capture, chunk=chunk)


def capture_checks(w):
    return list(dict.fromkeys(frames_checked(w.capture, c) for c in capture_chunks(w.capture)))



# -- the transfer rules' inputs (transfer.smk) ----------------------------------------------


def job_folder(pair, chunk):
    """The folder of a pair's job (chunks/{chunk}...), where it wrote its frames; ``pair``: the
    wildcards (capture, target, method_dir)."""
    photo = is_photo(TARGETS[pair["target"]])
    job = rules.analogy2d if photo else rules.transfer
    suffix = "" if photo else result_suffix(pair["target"])
    return at(str(job.output.frames), **(dict(pair) | {"suffix": suffix, "chunk": chunk}))


def pair_job_folders(w):
    """Every job folder of a pair and method's frames, in time order."""
    return [job_folder(dict(w.items()), chunk) for chunk in chunks(w.capture)]


def shapes_job_folder(w):
    return job_folder(dict(w.items()), SHAPES_CHUNK)


def made_frame(pair, frame):
    """One result frame's file in its job's folder: what a command reads; a rule takes the folder, its
    parent, as input (a file inside another job's folder output cannot be one)."""
    return job_folder(pair, chunk_of(pair["capture"], frame)) / f"{frame}{result_suffix(pair['target'])}"



# -- USD export's inputs (export.smk) -------------------------------------------------------


def is_usd_asset(capture, target):
    """Results on a USD asset's own prims: the target is USD and frames are on its mesh."""
    return TARGETS[target].suffix.lower() in USD_SUFFIXES and config["output_topology"] == "target"


def usd_template(w):
    """The mesh the frames are on: the target's own, or the source reduced by topology correction."""
    if config["output_topology"] == "target":
        return TARGETS[w.target]
    return at(rules.correspondence.output.reduced, capture=w.capture, target=w.target)


def chunk_points(w):
    """Every chunk's points of a pair and method, in time order."""
    suffix = result_suffix(w.target)
    return [at(rules.transfer.output.points, **dict(w.items()), chunk=c, suffix=suffix) for c in chunks(w.capture)]



# -- the rig's inputs (rig.smk) --------------------------------------------------------------


def shape_points(w):
    return at(rules.transfer.output.points, **dict(w.items()), chunk=SHAPES_CHUNK, suffix=result_suffix(w.target))


def capture_weights(w):
    """The capture's weights when it has frames as well as shapes, else none."""
    return [at(rules.shape_weights.output[0], capture=w.capture)] if CAPTURES[w.capture][1] else []


def rig_arguments(w, input):
    arguments = ["--names", json.dumps(config["shape_names"]), "--fps", str(config["fps"])]
    arguments += ["--meters-per-unit", str(config["meters_per_unit"]), "--up-axis", config["up_axis"]]
    arguments += ["--name", w.target]
    return shlex.join(arguments + (["--weights", *input.weights] if input.weights else []))



# -- the evaluation rules' inputs and arguments (evaluate.smk) ------------------------------


def chunk_references(w):
    """The references of a chunk's frames (3D), or []."""
    if w.chunk == SHAPES_CHUNK:
        try:
            return INPUTS.shape_references(w.capture, w.target)
        except ConfigError as error:
            raise WorkflowError(f"configuration: {error}") from None
    refs = references(w.capture, w.target)
    if not refs:
        return []
    first = sum(len(frames) for name, frames in chunks(w.capture).items() if name < w.chunk)
    return refs[first : first + len(chunk_frames(w))]


def chunk_scores(pair, chunk):
    """The scores of a 3D job's frames, which the job writes beside them (transfer.smk)."""
    return at(rules.transfer.output.scores, **(dict(pair) | {"chunk": chunk, "suffix": result_suffix(pair["target"])}))


SCORING_JOB = {"mem_mb": 2000, "runtime": 20}  # what the scoring asked for as a job of its own


def transfer_job(w):
    """A transfer job's memory (the larger of its two stages', stages/one_process.py) and time (theirs
    together)."""
    solve = mesh_job(source_neutral(w), target_neutral(w), len(chunk_frames(w)))
    if not SCORED_MESHES:
        return solve
    return {"mem_mb": max(solve["mem_mb"], SCORING_JOB["mem_mb"]), "runtime": solve["runtime"] + SCORING_JOB["runtime"]}


def chunk_scoring(w, input, output):
    """The transfer job's second stage, which scores its frames, where mesh results are scored."""
    if not SCORED_MESHES:
        return ""
    arguments = ["--source-neutral", input.neutral, "--source-frames", *input.frames]
    arguments += ["--source-landmarks", input.source_landmarks, "--target-neutral", input.target]
    arguments += ["--target-landmarks", input.target_landmarks, "--points", output.points]
    arguments += ["--references", *input.references, "--out-json", output.scores, "--cache-dir", OUTPUT_CACHE]
    return f"--then stages.evaluation.metrics {shlex.join(map(str, arguments))}"


def metrics_inputs(w):
    """3D: the chunks' scores, joined; 2D: the result photos and what scores them."""
    if not is_photo(TARGETS[w.target]):
        return {"scored": [chunk_scores(dict(w.items()), c) for c in chunks(w.capture)]}
    refs = references(w.capture, w.target)
    first_chunk = next(iter(chunks(w.capture)))
    return {
        "target": TARGETS[w.target],
        "target_landmarks": at(rules.analogy2d.output.landmarks, **dict(w.items()), chunk=first_chunk),
        "jobs": pair_job_folders(w),
        "references": refs,
        "reference_landmarks": INPUTS.exists_or_built([r.with_suffix(".landmarks.json") for r in refs]),
    }


def metrics_arguments(w, input):
    if "scored" in input.keys():
        return shlex.join(["--merge", *input.scored])
    arguments = ["--photos", "--target-neutral", input.target, "--target-landmarks", input.target_landmarks]
    results = [str(made_frame(dict(w.items()), f.stem)) for f in CAPTURES[w.capture][1]]
    return shlex.join(arguments + ["--results", *results, "--references", *input.references])


def pictured_points(w):
    """Only the chunks that hold the pictured frames: editing another frame leaves the pictures be."""
    names = set(picture_frames(w.capture))
    held = [c for c, frames in chunks(w.capture).items() if any(f.stem in names for f in frames)]
    suffix = result_suffix(w.target)
    return [at(rules.transfer.output.points, **dict(w.items()), chunk=c, suffix=suffix) for c in held]


def pictured_references(w):
    by_stem = {p.stem: p for p in references(w.capture, w.target)}
    return [by_stem[f] for f in picture_frames(w.capture)] if by_stem else []


def sheet_inputs(w):
    """Source neutral, source expression, target, then each method's result of the frame."""
    methods = pair_methods(w.capture, w.target)
    source_frame = next(f for f in frame_files(w.capture, CAPTURES[w.capture][1]) if f.stem == w.frame)
    jobs = [result.parent for result in sheet_results(w)]
    pictured = [CAPTURES[w.capture][0], source_frame, TARGETS[w.target]]
    if is_photo(TARGETS[w.target]):
        return {"pictured": pictured, "jobs": jobs, "landmarks": []}
    source_marks = at(rules.source_landmarks.output.landmarks, **dict(w.items()))
    target_marks = at(rules.target_landmarks.output.landmarks, **dict(w.items()))
    landmarks = [source_marks, source_marks] + [target_marks] * (1 + len(methods))
    return {"pictured": pictured, "jobs": jobs, "landmarks": landmarks}


def sheet_results(w):
    """Each method's result of the pictured frame, in its job's folder (sheet_inputs)."""
    pair = dict(w.items())
    return [made_frame(pair | {"method_dir": method_dir(m)}, w.frame) for m in pair_methods(w.capture, w.target)]


def evaluated_metrics():
    """Every pair's scores per method: of its frames, and of its shape set where it has one."""
    frames = [at(rules.metrics.output.json, capture=c, target=t, method_dir=method_dir(m))
              for c, t in PAIRS if evaluated(t) and CAPTURES[c][1] for m in pair_methods(c, t)]  # fmt: skip
    shapes = [at(rules.shape_set_metrics.output[0], capture=c, target=t, method_dir=method_dir(m))
              for c, t in PAIRS if evaluated(t) and c in SHAPES for m in pair_methods(c, t)]  # fmt: skip
    return frames + shapes


def evaluated_timing():
    return [at(rules.transfer.output.timing, capture=c, target=t, method_dir=method_dir(m), chunk=k,
               suffix=result_suffix(t))
            for c, t in PAIRS if evaluated(t) and not is_photo(TARGETS[t])
            for m in pair_methods(c, t) for k in chunks(c)]  # fmt: skip



# -- what `all` asks for --------------------------------------------------------------------------


def all_results():
    """Every pair's frames and USD (3D) per method; its metrics and pictures; the evaluation table."""
    files = []
    for capture, target in PAIRS:
        names = [f.stem for f in CAPTURES[capture][1]]
        three_d = not is_photo(TARGETS[target])
        for method in pair_methods(capture, target):
            pair = dict(capture=capture, target=target, method_dir=method_dir(method))
            if names:
                files.append(at(rules.frames.output[0], **pair))
            if capture in SHAPES:
                files += rig_results(capture, pair)
            if not names:  # a shape set alone: no animation to export, score or picture
                continue
            if three_d:
                files.append(at(rules.usd_export.output[0], **pair))
            if three_d and is_usd_asset(capture, target):
                files.append(at(rules.usd_over.output[0], **pair))
            if capture in INPUTS.video_captures and not three_d:
                files.append(at(rules.animation_video.output[0], **pair))
            if config["metrics"] and evaluated(target):
                files.append(at(rules.metrics.output.json, **pair))
            if config["pictures"] and evaluated(target) and three_d:
                files.append(at(rules.pictures.output[0], **pair))
            if config["preview"] and evaluated(target) and three_d:
                files.append(at(rules.preview.output[0], **pair))
        if not is_photo(TARGETS[target]):
            pictures = (rules.source_landmark_picture.output[0], rules.target_landmark_picture.output[0])
            files += [at(picture, capture=capture, target=target) for picture in pictures]
        if config["pictures"] and evaluated(target) and names:
            sheets = rules.sheet.output[0]
            files += [at(sheets, capture=capture, target=target, frame=n) for n in picture_frames(capture)]
    if config["metrics"] and evaluated_metrics():
        files.append(at(rules.evaluation.output.markdown))
    return list(dict.fromkeys(files))  # a capture's or target's landmark picture once, however many pairs


def rig_results(capture, pair):
    """A shape set's results on a pair: its shapes' folder, the rig, and with frames the rig's correction."""
    files = [at(rules.shapes.output[0], **pair)]
    if CAPTURES[capture][1]:
        files += [at(rules.rig.output.rig, **pair), at(rules.rig.output.residual, **pair)]
    else:
        files.append(at(rules.shape_set_rig.output.rig, **pair))
    if config["rig_usda"]:
        files.append(at(rules.rig_usda.output.rig, **pair))
    return files


def run_summary():
    """What a finished run made, where, and how to open it: a few lines for the terminal."""
    made = [Path(f) for f in all_results() if Path(f).exists()]
    if not made:
        return ""
    lines = ["", "Made:"]
    by_folder = {}
    for path in made:
        if path.name in ("frames", "shapes"):  # a folder of results
            by_folder[path] = [p for p in path.iterdir() if not p.name.startswith(".")]  # not Snakemake's stamp
            continue
        parent = path.parent if path.parent.name == "sheets" else path
        by_folder.setdefault(parent, []).append(path)
    usd = [p for p in by_folder if p.suffix == ".usdc"]
    for folder, paths in by_folder.items():
        what = f"{len(paths)} frames" if folder.name == "frames" else None
        what = f"{len(paths)} sheets" if folder.name == "sheets" else what
        what = f"{len(paths)} shapes" if folder.name == "shapes" else what
        if what is None and folder.is_dir():
            lines.append(f"  {folder}/")
        else:
            lines.append(f"  {folder}/ ({what})" if what else f"  {folder}")
    if usd:
        lines.append("Open a .usdc in Blender (File > Import > Universal Scene Description), usdview, Houdini,")
        lines.append("Maya or Omniverse.")
    if any(p.name == "animation_over.usdc" for p in usd):
        lines.append("animation_over.usdc is a layer of overs: sublayer it over your own asset.")
    if any(p.name == "rig.usdc" for p in usd):
        lines.append("rig.usdc: the shapes as blend shapes (Blender: shape keys) driven by the capture's weights;")
        lines.append("rig_residual.usdc: the same rig with what the weights miss, to play the capture exactly.")
    lines.append("Everything in one page: snakemake --report report.html")
    return "\n".join(lines)


localrules:
    all,
    check_target,
    cylindrical_source,
    frames,
    shapes,


wildcard_constraints:
    capture=r"[^/]+",
    target=r"[^/]+",
    method_dir="|".join(sorted(METHOD_OF_DIR)),  # "" (vtc) or "<baseline>/"
    chunk=r"chunk_\d+|shapes",
    frame=r"[^/]+",
    suffix=r"\.[A-Za-z0-9]+",
