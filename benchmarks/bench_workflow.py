"""The workflow's wall times on the ICT configuration: cold, no-op rerun, one edited frame.

    python benchmarks/bench_workflow.py [--ict ../shared/data/ict-facekit] [--frames 300] [--cores 2] \\
        [--frames-per-job 25] [--no-shipped] [--out FILE]

Builds the ICT capture (300 frames of the 9.4k-vertex face region; two target
identities, one remeshed) in a temporary working directory, then times
``snakemake --cores 2`` from empty results, a rerun with nothing changed, a
rerun after changing the content of one frame (the middle one, which is
pictured: its job's pictures and sheets rerun too), and one after changing
the last frame (not pictured; at 30 frames its job holds no pictured frame,
the common case of a long capture), each for one target and for both. The
no-op and each edit are run three times (each edit a new change of the same
frame), and the median and the worst are reported: the machine is noisy.
What a cold run costs beyond solving and writing the frames: both targets'
cold run again without pictures (nor their heat maps and sheets, which
Open3D's Filament renders on the CPU here), and without pictures or metrics,
each twice, in turn with a second run with everything. Then the shipped
``config/ict.yaml`` (300 frames and 53 shapes onto both targets) from empty
results, its inputs built beforehand: at its own ``frames_per_job``, at the
default's, and at its own without pictures and without pictures or metrics,
in turn, twice (``--no-shipped``: not). Where the cold runs spend their
time: the job-seconds of each rule, from Snakemake's own records of its jobs
(``.snakemake/metadata``), in the first cold run of each kind.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.mesh_io import read_mesh, write_mesh  # noqa: E402
from stages.datasets.ict_capture import CAPTURE, TARGETS  # noqa: E402

ROUNDS = 3
SHIPPED = ROOT / "config" / "ict.yaml"


def job_seconds(workdir: Path, since: float) -> dict[str, tuple[int, float]]:
    """Per rule, the jobs Snakemake started in ``workdir`` after ``since`` (time.time()) and their seconds
    in all, from its records of them (.snakemake/metadata holds one per output file, each with its job's
    hash and its start and end, so a job of many outputs is counted once)."""
    spans: dict[tuple[str, int], list[float]] = {}
    for record in (workdir / ".snakemake" / "metadata").iterdir():
        meta = json.loads(record.read_text())
        if meta.get("starttime") is None or meta["starttime"] < since:
            continue
        start, end = spans.setdefault((meta["rule"], meta["job_hash"]), [meta["starttime"], meta["endtime"]])
        spans[meta["rule"], meta["job_hash"]] = [min(start, meta["starttime"]), max(end, meta["endtime"])]
    rules: dict[str, tuple[int, float]] = {}
    for (rule, _), (start, end) in spans.items():
        jobs, seconds = rules.get(rule, (0, 0.0))
        rules[rule] = (jobs + 1, seconds + end - start)
    return rules


def timed_cold(workdir: Path, cores: int, config: Path, extra: list[str], results: Path):
    """A run from empty ``results``, its hidden .cache of scores and pictures gone too (else a cold run
    takes another's): its wall time and its job-seconds by rule (job_seconds)."""
    subprocess.run(["rm", "-rf", str(results)], check=True)
    since = time.time()
    return run(workdir, cores, config, extra), job_seconds(workdir, since)


def job_seconds_table(figures: Figures, name: str, title: str, runs: dict[str, dict]) -> None:
    """One row per rule, the jobs and job-seconds of each run in ``runs`` (label -> job_seconds), the
    costliest rule of the first run first, and their sums last."""
    columns = ["rule"] + [f"{label}: {what}" for label in runs for what in ("jobs", "job-seconds")]
    rows = figures.table(name, title, columns)
    first = next(iter(runs.values()))
    rules = {rule for by_rule in runs.values() for rule in by_rule}
    rules = sorted(rules, key=lambda rule: -first.get(rule, (0, 0.0))[1])
    for rule in rules:
        row = [rule]
        for by_rule in runs.values():
            jobs, seconds = by_rule.get(rule, (0, 0.0))
            row += [jobs, round(seconds, 1)]
        rows.append(row)
    total = ["all"]
    for by_rule in runs.values():
        total += [sum(j for j, _ in by_rule.values()), round(sum(s for _, s in by_rule.values()), 1)]
    rows.append(total)


def run(workdir: Path, cores: int, config: Path, extra: list[str]) -> float:
    command = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "-d", str(workdir)]
    command += ["--cores", str(cores), "--configfile", str(config), "--quiet", "all", *extra]
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode:
        sys.exit(f"snakemake failed:\n{done.stderr[-3000:]}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--cores", type=int, default=2)
    parser.add_argument("--frames-per-job", type=int, default=25)
    parser.add_argument("--no-shipped", action="store_true", help="leave out config/ict.yaml's runs")
    add_out_argument(parser, "bench_workflow")
    args = parser.parse_args()
    figures = Figures("bench_workflow")
    rows = figures.table(
        "runs",
        f"Wall time of `snakemake` on the ICT configuration; the reruns, median and worst of {ROUNDS}",
        ["targets", "frames", "frames per job", "cores", "cold (s)", "no-op rerun (s)",
         "no-op rerun, worst (s)", "one frame edited (s)", "one frame edited, worst (s)",
         "the last frame edited (s)", "the last frame edited, worst (s)"],
    )  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        config = workdir / "ict.yaml"
        config.write_text(
            f"inputs: ict_capture\nict_facekit_dir: '{args.ict.resolve()}'\n"
            f"ict_capture_frames: {args.frames}\nresults_dir: results\n"
            f"frames_per_job: {args.frames_per_job}\n"
        )
        start = time.perf_counter()
        inputs = [str(workdir / "ict" / "captures" / CAPTURE / "neutral.obj")]
        inputs += [str(workdir / "ict" / "targets" / t / "neutral.obj") for t in TARGETS]
        run(workdir, args.cores, config, ["--until", "build_inputs"])
        built = time.perf_counter() - start
        print(f"building the ICT inputs ({args.frames} frames, {len(TARGETS)} targets): "
              f"{built:.1f} s (not counted below)")  # fmt: skip
        figures.number("building the ICT inputs, not counted in the runs (s)", round(built, 1))
        frames = workdir / "ict" / "captures" / CAPTURE / "frames"
        frame = frames / f"f{args.frames // 2:04d}.ply"  # f0150: a pictured frame
        last = frames / f"f{args.frames - 1:04d}.ply"
        for targets in ([next(iter(TARGETS))], list(TARGETS)):
            pairs = "[" + ", ".join(f"{{capture: {CAPTURE}, target: {t}}}" for t in targets) + "]"
            pair_config = workdir / f"pairs{len(targets)}.yaml"
            pair_config.write_text(config.read_text() + f"pairs: {pairs}\n")
            cold, cold_jobs = timed_cold(workdir, args.cores, pair_config, [], workdir / "results")
            reruns = [[run(workdir, args.cores, pair_config, []) for _ in range(ROUNDS)]]
            for edited in (frame, last):
                times = []
                for _ in range(ROUNDS):
                    mesh = read_mesh(edited)
                    write_mesh(mesh.with_vertices(mesh.vertices * 1.0001), edited)
                    times.append(run(workdir, args.cores, pair_config, []))
                reruns.append(times)
            noop, edit, edit_last = (statistics.median(times) for times in reruns)
            print(f"{len(targets)} target(s), {args.frames} frames in jobs of {args.frames_per_job}, "
                  f"--cores {args.cores}: cold {cold:.1f} s; median of {ROUNDS}: no-op rerun {noop:.1f} s, "
                  f"one frame edited {edit:.1f} s, the last frame edited {edit_last:.1f} s")  # fmt: skip
            row = [len(targets), args.frames, args.frames_per_job, args.cores, round(cold, 1)]
            rows.append(row + [round(f(times), 1) for times in reruns for f in (statistics.median, max)])
            if len(targets) > 1:
                costs_beside_the_solve(args, figures, workdir, pair_config, cold, cold_jobs)
    if not args.no_shipped:
        shipped_config(args, figures)
    figures.write(args.out)


# What the cold runs cost beyond solving and writing the frames: the same run without pictures (heat
# maps and sheets too, rendered by Open3D's Filament on the CPU here), and without pictures or metrics
# (whose self-intersection test is pymeshlab's); a label -> the --config it adds
WITHOUT = {
    "without pictures": ["pictures=false"],
    "without pictures or metrics": ["pictures=false", "metrics=false"],
}


def costs_beside_the_solve(
    args, figures: Figures, workdir: Path, config: Path, cold: float, cold_jobs
) -> None:
    """Both targets cold in each way of WITHOUT, twice, in turn with a second cold run with everything."""
    variants = {"with everything": [], **WITHOUT}
    colds = {label: [] for label in variants}
    colds["with everything"].append(cold)
    jobs = {"with everything": cold_jobs}
    for label in [*WITHOUT, "with everything", *WITHOUT]:
        extra = ["--config", *variants[label]] if variants[label] else []
        seconds, by_rule = timed_cold(workdir, args.cores, config, extra, workdir / "results")
        colds[label].append(seconds)
        jobs.setdefault(label, by_rule)
    rows = figures.table(
        "without",
        f"Both targets, {args.frames} frames, cold with everything and without pictures, or pictures and "
        "metrics (each twice, in turn)",
        ["run", "cold, first (s)", "cold, second (s)", "job-seconds (first)"],
    )
    for label, times in colds.items():
        rows.append([label, *(round(t, 1) for t in times), round(sum(s for _, s in jobs[label].values()), 1)])
    job_seconds_table(
        figures, "job_seconds", f"Job-seconds by rule of both targets' first cold runs, {args.frames} frames",
        {f"{args.frames} x 2, {label}": by_rule for label, by_rule in jobs.items()},
    )  # fmt: skip


def shipped_config(args, figures: Figures) -> None:
    """config/ict.yaml as a user runs it, cold: at its own frames_per_job, at the default's, and at its own
    in each way of WITHOUT, in turn, twice; and where its first pass of each kind spent its job-seconds."""
    import yaml

    shipped = yaml.safe_load(SHIPPED.read_text())
    own = shipped["frames_per_job"]
    schema = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())
    default = schema["properties"]["frames_per_job"]["default"]
    rows = figures.table(
        "shipped",
        "Wall time of `snakemake` on the shipped `config/ict.yaml` (300 frames and 53 shapes onto two "
        "targets) from empty results, its inputs built beforehand; each way in turn, twice",
        ["frames per job", "run", "cores", "cold, first pass (s)", "cold, second pass (s)"],
    )
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        given = ["--config", f"ict_facekit_dir={args.ict.resolve()}"]
        run(workdir, args.cores, SHIPPED, given + ["--until", "build_inputs"])
        results = workdir / shipped["results_dir"]
        variants = {(own, "with everything"): [], (default, "with everything"): []}
        variants.update({(own, label): extra for label, extra in WITHOUT.items()})
        colds = {variant: [] for variant in variants}
        jobs = {}
        for _ in range(2):
            for (size, label), extra in variants.items():
                added = given + [f"frames_per_job={size}", *extra]
                cold, by_rule = timed_cold(workdir, args.cores, SHIPPED, added, results)
                colds[size, label].append(cold)
                jobs.setdefault((size, label), by_rule)
                print(f"config/ict.yaml in jobs of {size}, {label}, --cores {args.cores}: cold {cold:.1f} s")
        rows += [
            [size, label, args.cores, *(round(t, 1) for t in times)] for (size, label), times in colds.items()
        ]
    job_seconds_table(
        figures, "shipped_job_seconds", "Job-seconds by rule of `config/ict.yaml`'s first cold pass",
        {f"in jobs of {size}, {label}": jobs[size, label] for size, label in variants if size == own},
    )  # fmt: skip


if __name__ == "__main__":
    main()
