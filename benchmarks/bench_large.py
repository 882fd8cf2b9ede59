"""Large input: the same-topology transfer on ~25k, 50k and 100k vertices, 300 frames each.

    python benchmarks/bench_large.py [--ict ../shared/data/ict-facekit] [--frames 300] \\
        [--sizes 25000 50000 100000] [--base head|face] [--cli-format obj|ply] [--no-cli] \\
        [--retarget N] [--out FILE]

The meshes are the ICT FaceKit head (or its face region) made denser by quad
midpoint subdivision: each polygon of n corners becomes n quads through its
centre and its edge midpoints. To reach a size between two levels, only the
first polygons (the face region comes first in ICT's order) are split, and the
unsplit polygons beside them take the new edge midpoints as extra corners, so
the mesh stays conforming (no T-junctions). The same linear map turns every
expression frame into the same topology. Source: one identity (the ICT
capture's actor) making the capture's 300-frame performance; target: another
identity (the capture's ``ict_b``), on the same mesh.

Each size runs in a fresh subprocess, so its peak RSS is its own:

- solve: what ``stages.transfer.transfer`` does, in memory (alignment, target
  factored once, per frame the source transforms and one back-substitution);
  the frames are solved in batches (``frames_per_solve``) as the stage
  does, and their making is not timed;
- cli: ``python -m stages.transfer`` on files in a temporary folder (source
  frames binary PLY, as ``stages.datasets.ict_capture`` writes them; neutrals and so the
  outputs in ``--cli-format``), once with one frame and once with all of them;
  per frame is the slope between the two; its peak RSS is the command's own.

``bytes/vertex`` is (peak RSS - the interpreter with the same imports and the
ICT data loaded) / vertices: constant across sizes when memory grows linearly.

``--retarget N`` also times the cross-topology path at the largest size: the
ICT capture's 9.4k-vertex face region retargeted through ``stages.chain``
(exact sampler) onto the subdivided head of another identity, N frames.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.mesh_io import Mesh, MeshWriter, write_mesh  # noqa: E402
from stages.datasets.ict_capture import ACTOR, TARGETS, performance_weights  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402

# --- subdivision -------------------------------------------------------------------------------


def _corners(counts: np.ndarray, indices: np.ndarray):
    """Per corner: its polygon, the next and the previous corner's vertex."""
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    face = np.repeat(np.arange(len(counts)), counts)
    position = np.arange(len(indices)) - starts[face]
    following = indices[starts[face] + (position + 1) % counts[face]]
    previous = indices[starts[face] + (position - 1) % counts[face]]
    return face, following, previous


def _edge_keys(a: np.ndarray, b: np.ndarray, n_v: int) -> np.ndarray:
    return np.minimum(a, b) * n_v + np.maximum(a, b)


def size_after_split(counts: np.ndarray, indices: np.ndarray, n_v: int, n_split: int) -> int:
    """Vertex count once the first ``n_split`` polygons are split (without building the mesh)."""
    face, following, _ = _corners(counts, indices)
    keys = _edge_keys(indices, following, n_v)
    order = np.lexsort((face, keys))
    first = np.ones(len(keys), dtype=bool)
    first[1:] = keys[order][1:] != keys[order][:-1]
    first_polygon = np.sort(face[order][first])  # the first polygon using each edge
    return n_v + n_split + int(np.searchsorted(first_polygon, n_split))


def midpoint_subdivide(counts: np.ndarray, indices: np.ndarray, n_v: int, n_split: int):
    """Split the first ``n_split`` polygons into quads; returns (counts, indices, S).

    S (V' x V, sparse) gives the new vertices from the old ones: V' = S @ V.
    """
    face, following, previous = _corners(counts, indices)
    split_corner = face < n_split
    keys = _edge_keys(indices, following, n_v)
    mid_keys = np.unique(keys[split_corner])
    n_mid = len(mid_keys)
    mid_base = n_v + n_split  # vertex ids: old, then polygon centres, then midpoints

    # the new vertices as averages of old ones
    rows = [np.arange(n_v), mid_base + np.arange(n_mid), mid_base + np.arange(n_mid)]
    cols = [np.arange(n_v), mid_keys // n_v, mid_keys % n_v]
    vals = [np.ones(n_v), np.full(n_mid, 0.5), np.full(n_mid, 0.5)]
    centre_corner = np.flatnonzero(split_corner)
    rows.append(n_v + face[centre_corner])
    cols.append(indices[centre_corner])
    vals.append(1.0 / counts[face[centre_corner]])
    n_new = mid_base + n_mid
    S = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_new, n_v)
    )

    # split polygons: one quad per corner (corner, next midpoint, centre, previous midpoint)
    c = centre_corner
    mid_next = mid_base + np.searchsorted(mid_keys, keys[c])
    mid_prev = mid_base + np.searchsorted(mid_keys, _edge_keys(previous[c], indices[c], n_v))
    quads = np.stack([indices[c], mid_next, n_v + face[c], mid_prev], axis=1)

    # unsplit polygons: each corner, then its edge's midpoint where that edge was split
    u = np.flatnonzero(~split_corner)
    at = np.minimum(np.searchsorted(mid_keys, keys[u]), max(n_mid - 1, 0))
    has_mid = (mid_keys[at] == keys[u]) if n_mid else np.zeros(len(u), dtype=bool)
    per_corner = 1 + has_mid
    ring = np.empty(per_corner.sum(), dtype=np.int64)
    first = np.concatenate([[0], np.cumsum(per_corner)[:-1]])
    ring[first] = indices[u]
    ring[first[has_mid] + 1] = mid_base + at[has_mid]
    ring_face = np.repeat(face[u], per_corner)
    # Those that got a midpoint are fanned into triangles around their centre: a polygon
    # with a straight corner would have a zero-area triangle in any fan, which readers
    # (MeshLab) may drop, so they would not read back as the same topology.
    transition = np.zeros(len(counts), dtype=bool)
    transition[face[u][has_mid]] = True
    t_faces = np.flatnonzero(transition)
    t_id = np.full(len(counts), -1)
    t_id[t_faces] = n_new + np.arange(len(t_faces))
    t_corner = np.flatnonzero(transition[face[u]])
    averages = S.tocoo()
    rows = [averages.row, t_id[face[u][t_corner]]]
    cols = [averages.col, indices[u][t_corner]]
    vals = [averages.data, 1.0 / counts[face[u][t_corner]]]
    S = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_new + len(t_faces), n_v),
    )
    in_transition = transition[ring_face]
    ring_count = np.bincount(ring_face, minlength=len(counts))
    ring_start = np.concatenate([[0], np.cumsum(ring_count)[:-1]])
    position = np.arange(len(ring)) - ring_start[ring_face]
    ring_next = ring[ring_start[ring_face] + (position + 1) % ring_count[ring_face]]
    triangles = np.stack(
        [t_id[ring_face[in_transition]], ring[in_transition], ring_next[in_transition]], axis=1
    )
    keep = ~in_transition
    kept_counts = ring_count[n_split:][~transition[n_split:]].astype(np.int64)

    new_counts = np.concatenate(
        [np.full(len(quads), 4, dtype=np.int64), np.full(len(triangles), 3, dtype=np.int64), kept_counts]
    )
    new_indices = np.concatenate([quads.ravel(), triangles.ravel(), ring[keep]])
    return new_counts, new_indices, S


def dense_mesh(base: Mesh, n_vertices: int) -> tuple[Mesh, sp.csr_matrix]:
    """``base`` subdivided to about ``n_vertices`` (at least ``base``); and S (V' x V_base)."""
    counts, indices = base.face_vertex_counts, base.face_vertex_indices.astype(np.int64)
    n_v = base.n_vertices
    S = sp.identity(n_v, format="csr")
    while n_v < n_vertices:
        whole = size_after_split(counts, indices, n_v, len(counts))
        if whole <= n_vertices:
            n_split = len(counts)
        else:  # the fewest first polygons that reach the size
            lo, hi = 0, len(counts)
            while lo < hi:
                mid = (lo + hi) // 2
                if size_after_split(counts, indices, n_v, mid) >= n_vertices:
                    hi = mid
                else:
                    lo = mid + 1
            n_split = lo
        counts, indices, step = midpoint_subdivide(counts, indices, n_v, n_split)
        S = (step @ S).tocsr()
        n_v = S.shape[0]
    return Mesh(S @ base.vertices, counts, indices), S


# --- the data ----------------------------------------------------------------------------------


def ict_data(args):
    kit = ICTFaceKit(args.ict)
    base = kit.neutral if args.base == "head" else kit.face_region()
    base = Mesh(base.vertices, base.face_vertex_counts, base.face_vertex_indices)  # no UVs
    n_base = base.n_vertices
    actor = kit.vertices(identity=ACTOR)[:n_base]
    target = kit.vertices(identity=TARGETS["ict_b"])[:n_base]
    weights = performance_weights(args.frames)
    for frame in weights:  # load every delta now, so later memory is the method's
        for name in frame:
            kit.delta(name)
    return kit, base, actor, target, weights


def frame_vertices(kit, actor, weights, S):
    """The source frame's vertices on the dense mesh (made on demand, not kept)."""
    vertices = actor.copy()
    for name, weight in weights.items():
        vertices += weight * kit.delta(name)[: len(actor)]
    return S @ vertices


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


# --- children ----------------------------------------------------------------------------------


def child_solve(args) -> dict:
    from stages.core.similarity import apply_transform, similarity_transform
    from stages.core.vtc import SourceNeutral, VTCSolver, frames_per_solve

    kit, base, actor, target, weights = ict_data(args)
    baseline = rss_mb()
    mesh, S = dense_mesh(base, args.size)
    source_neutral = S @ actor
    target_mesh = mesh.with_vertices(S @ target)
    del mesh

    start = time.perf_counter()
    to_target = similarity_transform(source_neutral, target_mesh.vertices)
    solver = VTCSolver(target_mesh)
    source = SourceNeutral(solver.tents, apply_transform(to_target, source_neutral))
    factor = time.perf_counter() - start
    peak_after_factor = peak_mb()

    solve_time = 0.0
    first_error = None
    size = frames_per_solve(target_mesh.n_vertices)
    for first in range(0, len(weights), size):  # batched, as stages.transfer solves them
        batch = [frame_vertices(kit, actor, w, S) for w in weights[first : first + size]]
        start = time.perf_counter()
        results = solver.solve(*source.frames([apply_transform(to_target, f) for f in batch]))
        solve_time += time.perf_counter() - start
        if first == 0 and not weights[0]:  # the performance starts at rest: the result must be the target
            first_error = float(np.abs(results[0] - target_mesh.vertices).max())
    return {
        "vertices": target_mesh.n_vertices,
        "polygons": target_mesh.n_faces,
        "factor_s": factor,
        "solve_ms": solve_time / len(weights) * 1e3,
        "baseline_mb": baseline,
        "peak_after_factor_mb": peak_after_factor,
        "peak_mb": peak_mb(),
        "rest_frame_error": first_error,
    }


def run_measured(command: list[str]) -> tuple[float, float, str]:
    """Run a command; its wall time, its own peak RSS (MB) and stderr."""
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    stderr = process.stderr.read().decode()
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if process.returncode:
        raise RuntimeError(f"{' '.join(command)} failed ({process.returncode}): {stderr}")
    return wall, usage.ru_maxrss / 1024, stderr


def child_cli(args) -> dict:
    kit, base, actor, target, weights = ict_data(args)
    mesh, S = dense_mesh(base, args.size)
    suffix = "." + args.cli_format
    with tempfile.TemporaryDirectory(prefix="bench_large_") as tmp:
        tmp = Path(tmp)
        write_mesh(mesh.with_vertices(S @ actor), tmp / f"source{suffix}")
        write_mesh(mesh.with_vertices(S @ target), tmp / f"target{suffix}")
        writer = MeshWriter(mesh, ".ply")
        paths = []
        for k, frame_weights in enumerate(weights):
            paths.append(tmp / "frames" / f"f{k:04d}.ply")
            paths[-1].parent.mkdir(exist_ok=True)
            writer.write(frame_vertices(kit, actor, frame_weights, S), paths[-1])
        command = [sys.executable, "-m", "stages.transfer", "--source-neutral", str(tmp / f"source{suffix}")]
        command += ["--target-neutral", str(tmp / f"target{suffix}"), "--out-dir", str(tmp / "out")]
        one, one_peak, _ = run_measured(command + ["--source-frames", str(paths[0])])
        many, many_peak, stderr = run_measured(command + ["--source-frames", *map(str, paths)])
        frame_bytes = paths[0].stat().st_size
        out_bytes = (tmp / "out" / f"f0000{suffix}").stat().st_size
    return {
        "vertices": mesh.n_vertices,
        "cli_one_s": one,
        "cli_many_s": many,
        "cli_ms": (many - one) / (len(paths) - 1) * 1e3,
        "cli_one_peak_mb": one_peak,
        "cli_peak_mb": many_peak,
        "cli_stderr": stderr.strip(),
        "frame_file_mb": frame_bytes / 2**20,
        "output_file_mb": out_bytes / 2**20,
    }


def child_retarget(args) -> dict:
    from stages.chain import correspond
    from stages.core.landmarks import Landmarks, closest_points
    from stages.datasets.ict_capture import landmarks_of

    kit, base, actor, target, weights = ict_data(args)
    face = kit.face_region(kit.vertices(identity=ACTOR))
    face = Mesh(face.vertices, face.face_vertex_counts, face.face_vertex_indices)
    n_face = face.n_vertices
    target_head = base.with_vertices(target)
    target_landmarks = landmarks_of(kit, kit.neutral.with_vertices(kit.vertices(identity=TARGETS["ict_b"])))
    baseline = rss_mb()
    mesh, S = dense_mesh(target_head, args.size)
    dense_target = mesh.with_vertices(S @ target)
    target_landmarks = Landmarks(closest_points(dense_target, target_landmarks.points)[0])
    start = time.perf_counter()
    chain = correspond(face, landmarks_of(kit, face), dense_target, target_landmarks, sampler="exact")
    correspond_s = time.perf_counter() - start
    start = time.perf_counter()
    retargeter = chain.retargeter(dense_target)
    setup_s = time.perf_counter() - start
    peak_after_setup = peak_mb()
    times = []
    n = min(args.retarget, len(weights))
    picks = np.linspace(0, len(weights) - 1, n).round().astype(int)
    for k in picks:
        frame = (actor + sum(w * kit.delta(name)[: len(actor)] for name, w in weights[k].items()))[:n_face]
        start = time.perf_counter()
        retargeter.frame(frame)
        times.append(time.perf_counter() - start)
    return {
        "vertices": dense_target.n_vertices,
        "source_vertices": n_face,
        "correspond_s": correspond_s,
        "setup_s": setup_s,
        "frame_ms": float(np.mean(times) * 1e3),
        "frames": int(n),
        "baseline_mb": baseline,
        "peak_after_setup_mb": peak_after_setup,
        "peak_mb": peak_mb(),
    }


# --- parent ------------------------------------------------------------------------------------


def run_child(args, kind: str, size: int) -> dict:
    command = [sys.executable, __file__, "--child", kind, "--size", str(size), "--ict", str(args.ict)]
    command += ["--frames", str(args.frames), "--base", args.base, "--cli-format", args.cli_format]
    command += ["--retarget", str(args.retarget)]
    process = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if process.returncode:
        raise RuntimeError(f"{kind} child for {size} vertices failed:\n{process.stderr}")
    return json.loads(process.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--frames", type=int, default=300)
    parser.add_argument("--sizes", type=int, nargs="+", default=[25000, 50000, 100000])
    parser.add_argument("--base", choices=["head", "face"], default="head")
    parser.add_argument("--cli-format", choices=["obj", "ply"], default="obj")
    parser.add_argument("--no-cli", action="store_true", help="skip the command-line runs")
    parser.add_argument("--retarget", type=int, default=0, metavar="N", help="cross-topology check, N frames")
    parser.add_argument("--child", choices=["solve", "cli", "retarget"], help=argparse.SUPPRESS)
    parser.add_argument("--size", type=int, help=argparse.SUPPRESS)
    add_out_argument(parser, "bench_large")
    args = parser.parse_args()
    if args.child:
        child = {"solve": child_solve, "cli": child_cli, "retarget": child_retarget}[args.child]
        print(json.dumps(child(args)))
        return

    print(f"ICT FaceKit {args.base}, midpoint-subdivided; {args.frames} frames; one process per size")
    figures = Figures("bench_large")
    rows = figures.table(
        "sizes",
        f"ICT FaceKit {args.base}, midpoint-subdivided; {args.frames} frames; one process per size",
        ["vertices", "factor (s)", "solve (ms/frame)", "CLI (ms/frame)", "peak (MB)", "bytes/vertex",
         "CLI peak (MB)", "CLI bytes/vertex/frame", "rest frame error"],
    )  # fmt: skip
    header = (
        f"{'vertices':>9} {'factor s':>9} {'solve ms/f':>11} {'CLI ms/f':>9} {'peak MB':>8} "
        f"{'B/vertex':>9} {'CLI peak MB':>12} {'CLI B/v/f':>10} {'rest err':>9}"
    )
    print(header)
    for size in args.sizes:
        solve = run_child(args, "solve", size)
        cli = None if args.no_cli else run_child(args, "cli", size)
        v = solve["vertices"]
        per_vertex = (solve["peak_mb"] - solve["baseline_mb"]) * 2**20 / v
        cli_ms = f"{cli['cli_ms']:>9.1f}" if cli else f"{'-':>9}"
        cli_peak = f"{cli['cli_peak_mb']:>12.0f}" if cli else f"{'-':>12}"
        # the command holds every frame it read: its growth over the one-frame run, per vertex per frame
        cli_pvf = (
            f"{(cli['cli_peak_mb'] - cli['cli_one_peak_mb']) * 2**20 / v / (args.frames - 1):>10.1f}"
            if cli
            else f"{'-':>10}"
        )
        err = solve["rest_frame_error"]
        print(
            f"{v:>9} {solve['factor_s']:>9.2f} {solve['solve_ms']:>11.1f} {cli_ms} {solve['peak_mb']:>8.0f} "
            f"{per_vertex:>9.0f} {cli_peak} {cli_pvf} {err if err is None else f'{err:.0e}':>9}",
            flush=True,
        )
        rows.append([
            v, round(solve["factor_s"], 2), round(solve["solve_ms"], 1),
            round(cli["cli_ms"], 1) if cli else None, round(solve["peak_mb"]), round(per_vertex),
            round(cli["cli_peak_mb"]) if cli else None,
            round((cli["cli_peak_mb"] - cli["cli_one_peak_mb"]) * 2**20 / v / (args.frames - 1), 1)
            if cli else None,
            None if err is None else float(f"{err:.0e}"),
        ])  # fmt: skip
        print(f"  solve: {json.dumps(solve)}", file=sys.stderr)
        if cli:
            print(f"  cli: {json.dumps(cli)}", file=sys.stderr)
    if args.retarget:
        result = run_child(args, "retarget", max(args.sizes))
        print(
            f"\ncross-topology (stages.chain.correspond, exact sampler): "
            f"ICT face {result['source_vertices']} "
            f"vertices onto {result['vertices']}: correspondence {result['correspond_s']:.1f} s, "
            f"retargeter setup {result['setup_s']:.1f} s, {result['frame_ms']:.0f} ms/frame "
            f"({result['frames']} frames), peak {result['peak_mb']:.0f} MB "
            f"(after setup {result['peak_after_setup_mb']:.0f}, interpreter {result['baseline_mb']:.0f})"
        )
        retarget = figures.table(
            "retarget",
            "Cross-topology (stages.chain.correspond, exact sampler): the ICT face onto the largest size",
            ["source vertices", "target vertices", "correspondence (s)", "retargeter setup (s)",
             "per frame (ms)", "frames", "peak (MB)", "peak after setup (MB)", "interpreter (MB)"],
        )  # fmt: skip
        retarget.append([result["source_vertices"], result["vertices"], round(result["correspond_s"], 1),
                         round(result["setup_s"], 1), round(result["frame_ms"]), result["frames"],
                         round(result["peak_mb"]), round(result["peak_after_setup_mb"]),
                         round(result["baseline_mb"])])  # fmt: skip
    figures.write(args.out)


if __name__ == "__main__":
    main()
