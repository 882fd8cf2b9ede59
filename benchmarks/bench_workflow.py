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
Then the shipped ``config/ict.yaml`` (300 frames and 53 shapes onto both
targets) from empty results, its inputs built beforehand: at its own
``frames_per_job`` and at the default's, in turn, twice (``--no-shipped``: not).
"""

from __future__ import annotations

import argparse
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
            cold = run(workdir, args.cores, pair_config, [])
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
            for path in (workdir / "results").glob("*"):
                subprocess.run(["rm", "-rf", str(path)], check=True)
    if not args.no_shipped:
        shipped_config(args, figures)
    figures.write(args.out)


def shipped_config(args, figures: Figures) -> None:
    """config/ict.yaml as a user runs it, cold: at its own frames_per_job and at the default's, in turn."""
    import yaml

    shipped = yaml.safe_load(SHIPPED.read_text())
    own = shipped["frames_per_job"]
    schema = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())
    default = schema["properties"]["frames_per_job"]["default"]
    rows = figures.table(
        "shipped",
        "Wall time of `snakemake` on the shipped `config/ict.yaml` (300 frames and 53 shapes onto two "
        "targets) from empty results, its inputs built beforehand; the sizes in turn, twice",
        ["frames per job", "cores", "cold, first pass (s)", "cold, second pass (s)"],
    )
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        given = ["--config", f"ict_facekit_dir={args.ict.resolve()}"]
        run(workdir, args.cores, SHIPPED, given + ["--until", "build_inputs"])
        results = workdir / shipped["results_dir"]
        colds = {own: [], default: []}
        for _ in range(2):
            for size in colds:
                subprocess.run(["rm", "-rf", str(results)], check=True)
                cold = run(workdir, args.cores, SHIPPED, given + [f"frames_per_job={size}"])
                colds[size].append(cold)
                print(f"config/ict.yaml in jobs of {size}, --cores {args.cores}: cold {cold:.1f} s")
        rows += [[size, args.cores, *(round(t, 1) for t in times)] for size, times in colds.items()]


if __name__ == "__main__":
    main()
