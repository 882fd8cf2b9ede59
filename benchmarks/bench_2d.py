"""2D analogy with a known answer across people (rendered ICT heads), and on the London Set.

    python benchmarks/bench_2d.py [--ict ../shared/data/ict-facekit] \\
        [--london ../shared/data/london-face-set] [--people 001 004 ...] [--full-size] [--sheets DIR] \\
        [--out FILE]

First, ICT FaceKit heads rendered as photos (benchmarks/rendered_heads.py): A's
expression onto B, scored against B's own render in the face, the eyes and the
mouth, with a sheet of each expression's worst pair (its eyes and mouth
enlarged) in docs/images/rendered_2d_worst.png; where that error lies: each
person's neutral render warped by its own true motion and changed in nothing
else, against its own expression; with ``--full-size``, also at 1152 x 1152
on four pairs and three expressions. Then, for each London Set
person, A's neutral -> smile is mapped onto A's own neutral photo (paper
Fig. 15): the result should reproduce A's smiling photo (aligned into the
neutral's frame). Prints PSNR and SSIM of the luminance inside the face (the
landmarks' hull) for VTC, for ERI and for the geometric warp alone, at
311 x 419 (the paper's size), then what each method loses there: VTC given the
smiling photo's own exterior as its boundary and the source's transforms in
the margin too (exact, up to float32), ERI without its ratio filter (exact by
construction: the target is the source); and the time of each method's
appearance step, with VTC's solve (sparse factorization and back-substitution)
on its own; then feral's and cholespy's time for the first person's system, and
the same at the full 1350 x 1350 (``--full-size``). Before that: the lighting
checks (a synthetic pair with a known answer, the source side-lit; the
cross-person pairs again onto their target under a multiplicative side light),
the cross-person sheets, and where MediaPipe's iris model finds each iris on
the cross-person results, against the target's iris moved by the source's gaze
change. Photos: DeBruine & Jones (2017), CC BY 4.0.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.analogy2d import analogy, eri_appearance, fill_openings, frame_geometry, vtc_appearance  # noqa: E402
from stages.core.image_io import read_image, write_image  # noqa: E402
from stages.core.photo_landmarks import detect_landmarks_2d  # noqa: E402
from stages.evaluation.metrics import image_scores  # noqa: E402

# --full-size: the rendered known answer also at 3 times its size, on fewer pairs and expressions
LARGE_PAIRS = 4
LARGE_EXPRESSIONS = ("smile", "jaw_open", "blink")


def load(path: Path, size: tuple[int, int] | None):
    import cv2

    rgb, _ = read_image(path)
    if size is not None:  # crop the square photo to the paper's aspect, then scale
        h, w = rgb.shape[:2]
        crop_w = int(h * size[0] / size[1])
        rgb = rgb[:, (w - crop_w) // 2 : (w + crop_w) // 2]
        rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    return rgb


def scores(result, truth, mask):
    """PSNR and SSIM inside the face, as the workflow's metrics stage computes them."""
    figures = image_scores(result, truth, mask)
    return figures["psnr"], figures["ssim"]


def luminance_change(result, geometry) -> np.ndarray:
    """Per pixel, how much a result brightens (+) or darkens (-) the warped target's luminance."""
    from stages.core.image_io import rgb_to_yuv

    return rgb_to_yuv(result)[..., 0] - rgb_to_yuv(geometry.target_warped)[..., 0]


def luminance_shift(result, geometry) -> float:
    """How much a result brightens (+) or darkens (-) the face, on average, against the warped target."""
    return float(luminance_change(result, geometry)[geometry.features].mean())


def lighting_experiment() -> list[list]:
    """The paper's claim against ERI, with a known answer: one synthetic person, the source pair
    lit from the side and darker, the target lit from the front; the truth is the expression
    rendered under the target's light."""
    from stages.core.render import render_front
    from stages.datasets.demo import _pixels, actor, demo_weights, expression_landmarks

    face, weights = actor(), demo_weights(30)[12]  # smile and brow raise
    front, up = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])

    def photo(mesh, framing, light):
        image, camera = render_front(mesh, front, up, 320, framing, light)
        return image.astype(np.float32) / 255, camera

    target, camera = photo(face.mesh, None, [0, 0, -1])
    framing = (camera[0], camera[4])
    expressive_mesh = face.mesh.with_vertices(face.expression(weights))
    side = [0.9, 0.0, -0.45]
    source, _ = photo(face.mesh, framing, side)
    expressive, _ = photo(expressive_mesh, framing, side)
    truth, _ = photo(expressive_mesh, framing, [0, 0, -1])

    def pixels(marks):
        return marks.mapped(lambda p: _pixels(p, camera))

    neutral_marks = pixels(face.landmarks())
    geometry = frame_geometry(
        source, neutral_marks, expressive, pixels(expression_landmarks(face, weights)), target, neutral_marks
    )
    rows = [
        ("vtc", vtc_appearance(geometry)),
        ("eri", eri_appearance(geometry)),
        ("warp", geometry.target_warped),
    ]
    print(
        "-- different lighting (synthetic; source side-lit, target front-lit), PSNR / SSIM against the truth:"
    )
    print("   " + ", ".join(f"{name} {' / '.join(f'{x:.3g}' for x in scores(out, truth, geometry.features))}"
                           for name, out in rows))  # fmt: skip
    return [[name, *(float(f"{x:.3g}") for x in scores(out, truth, geometry.features))] for name, out in rows]


def save_sheets(london: Path, pairs: list[tuple[str, str]], folder: Path) -> list[list]:
    """Side-by-side pictures: source neutral, source smiling, target, VTC, ERI."""
    folder.mkdir(parents=True, exist_ok=True)
    shifts = []
    for a, b in pairs:
        neutral = load(london / "neutral_front" / f"{a}_03.jpg", (311, 419))
        smile = load(london / "smiling_front" / f"{a}_08.jpg", (311, 419))
        target = load(london / "neutral_front" / f"{b}_03.jpg", (311, 419))
        marks = [detect_landmarks_2d(x, name) for x, name in ((neutral, a), (smile, a), (target, b))]
        geometry = frame_geometry(neutral, marks[0], smile, marks[1], target, marks[2])
        vtc, eri = analogy(geometry, "vtc"), analogy(geometry, "eri")  # as the 2D stage writes them
        write_image(folder / f"{a}_smile_onto_{b}.png", np.concatenate([neutral, smile, target, vtc, eri], 1))
        shifts.append(tuple(luminance_shift(x, geometry) for x in (vtc, eri)))
    print(f"-- cross-person sheets (source neutral, source smile, target, VTC, ERI) in {folder}")
    print("   mean luminance change in the face over the warped target (0-1), VTC | ERI: " + ", ".join(
        f"{a}->{b} {v:+.3f} | {e:+.3f}" for (a, b), (v, e) in zip(pairs, shifts, strict=True)))  # fmt: skip
    print("   photos: DeBruine & Jones (2017), Face Research Lab London Set, CC BY 4.0")
    return [[f"{a} -> {b}", round(v, 3), round(e, 3)] for (a, b), (v, e) in zip(pairs, shifts, strict=True)]


def iris_experiment(london: Path, pairs: list[tuple[str, str]]) -> list[list]:
    """Per cross-person pair (311 x 419) and eye: how far the iris that MediaPipe's iris model finds on
    each method's result lies from where the warp takes the target's (its own iris moved by the
    source's gaze change), and that gaze change itself, in pixels. A ghost of the source's iris beside
    the target's pulls the centre found towards it."""
    from stages.analogy2d import N_IBUG, feature_motion, shared_extras

    rows = []
    for a, b in pairs:
        photos = [load(london / folder / f"{person}_{shot}.jpg", (311, 419))
                  for folder, person, shot in (("neutral_front", a, "03"), ("smiling_front", a, "08"),
                                               ("neutral_front", b, "03"))]  # fmt: skip
        marks = [detect_landmarks_2d(x, name) for x, name in zip(photos, (a, a, b), strict=True)]
        motion = feature_motion(*marks)
        names = sorted(set(shared_extras(marks[0], marks[2])) & set(marks[1].extra))
        expected = {iris: motion.t_moved[N_IBUG + names.index(iris)] for iris in ("iris_right", "iris_left")}
        geometry = frame_geometry(photos[0], marks[0], photos[1], marks[1], photos[2], marks[2])
        row = [f"{a} -> {b}"]
        for method in ("vtc", "eri"):
            found = detect_landmarks_2d(analogy(geometry, method), f"{a} onto {b}").extra
            row += [round(float(np.linalg.norm(found[iris] - at)), 2) for iris, at in expected.items()]
        row += [round(float(np.linalg.norm(marks[2].extra[iris] - at)), 2) for iris, at in expected.items()]
        rows.append(row)
    worst = [max(row[k] for row in rows) for k in range(1, 5)]
    print("-- irises on the cross-person results, px from the target's iris moved by the source's gaze: "
          f"worst VTC {max(worst[:2]):.2f}, ERI {max(worst[2:]):.2f}")  # fmt: skip
    return rows


factoring: list[float] = []  # seconds of each sparse factorization in the step being timed
solving: list[float] = []  # seconds of each back-substitution through such a factor
factored_systems: list = []  # each size's first factored system, for compare_solvers()


def side_light(image: np.ndarray, landmarks) -> np.ndarray:
    """A strong, smooth side light: a multiplicative gradient, 1 at the face's left edge, 1/4 at its right."""
    x = landmarks.points[:, 0]
    across = np.clip((np.arange(image.shape[1]) - x.min()) / (x.max() - x.min()), 0, 1)
    return np.broadcast_to(np.exp(np.log(0.25) * across)[None, :, None], image.shape).astype(np.float32)


def relit_target_experiment(london: Path, pairs: list[tuple[str, str]]) -> list[list]:
    """The issue's lighting check on real photos: each transfer again onto its target under a side light.

    A method that keeps the target's light gives, on the relit target, its
    result on the unlit target times the (warped) light. Printed per method:
    PSNR / SSIM of the relit result against that, and how strongly the relit
    result carries the expression's luminance change (over the warped target)
    against the unlit one, in the face's brighter and darker halves (least
    squares factor; the light there for comparison).
    """
    print("-- cross-person onto the target under a side light (1 to 1/4 across the face): "
          "relit result against light x unlit result, psnr/ssim; "
          "expression change carried, bright | dark half")  # fmt: skip
    table = []
    for a, b in pairs:
        neutral = load(london / "neutral_front" / f"{a}_03.jpg", (311, 419))
        smile = load(london / "smiling_front" / f"{a}_08.jpg", (311, 419))
        target = load(london / "neutral_front" / f"{b}_03.jpg", (311, 419))
        marks = [detect_landmarks_2d(x, name) for x, name in ((neutral, a), (smile, a), (target, b))]
        light = side_light(target, marks[2])
        unlit = frame_geometry(neutral, marks[0], smile, marks[1], target, marks[2])
        lit = frame_geometry(neutral, marks[0], smile, marks[1], target * light, marks[2])
        # the light as the target moves it: the same warp, through the same landmarks
        warped_light = frame_geometry(neutral, marks[0], smile, marks[1], light, marks[2]).target_warped
        face = lit.features
        centre = marks[2].points[:, 0].mean()
        halves = [face & (np.arange(face.shape[1]) < centre), face & (np.arange(face.shape[1]) >= centre)]
        row = []
        for name, method in (("vtc", vtc_appearance), ("eri", eri_appearance)):
            plain, relit = method(unlit), method(lit)
            psnr, ssim = scores(relit, np.clip(plain * warped_light, 0, 1), face)
            change_plain = luminance_change(plain, unlit)
            change_relit = luminance_change(relit, lit)
            carried = [
                (change_relit[h] * change_plain[h]).sum() / (change_plain[h] ** 2).sum() for h in halves
            ]
            row.append(f"{name} {psnr:5.1f} dB / {ssim:.3f}, {carried[0]:.2f} | {carried[1]:.2f}")
            lights_mean = [round(warped_light[..., 0][h].mean(), 2) for h in halves]
            table.append([f"{a} -> {b}", name, round(psnr, 1), round(ssim, 3), round(carried[0], 2),
                          round(carried[1], 2), *lights_mean])  # fmt: skip
        lights = " | ".join(f"{warped_light[..., 0][h].mean():.2f}" for h in halves)
        print(f"   {a}->{b}: " + "; ".join(row) + f" (light {lights})")
    return table


def timed_factorization(factorize):
    """``stages.core.vtc.factorize_spd``, recording how long each factorization and each solve takes."""

    def factorize_and_time(matrix, *args, **kwargs):
        start = time.perf_counter()
        solve = factorize(matrix, *args, **kwargs)
        factoring.append(time.perf_counter() - start)
        factored_systems.append(matrix)

        def solve_and_time(rhs):
            start = time.perf_counter()
            solution = solve(rhs)
            solving.append(time.perf_counter() - start)
            return solution

        return solve_and_time

    return factorize_and_time


def compare_solvers(factorize, matrix, repeats: int = 3) -> tuple[int, float, float]:
    """Factor one 2D system with each of factorize_spd's solvers, interleaved; one solve each."""
    rhs = matrix @ np.ones(matrix.shape[0])
    times = {1: [], None: []}
    for _ in range(repeats):
        for solves in times:
            start = time.perf_counter()
            factorize(matrix, solves)(rhs)
            times[solves].append(time.perf_counter() - start)
    once, many = np.median(times[1]), np.median(times[None])
    print(f"   that system ({matrix.shape[0]} unknowns), factor + one solve, median of {repeats}: "
          f"feral {once:.2f} s, cholespy {many:.2f} s ({many / once:.1f}x)")  # fmt: skip
    return matrix.shape[0], float(once), float(many)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--london", type=Path, default=ROOT.parent / "shared" / "data" / "london-face-set")
    parser.add_argument("--people", nargs="+", default=["001", "002", "004", "006", "009", "012"])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    parser.add_argument("--full-size", action="store_true", help="also time 1350 x 1350")
    parser.add_argument(
        "--sheets", type=Path, default=ROOT / "results" / "bench_2d", help="where pictures go"
    )
    add_out_argument(parser, "bench_2d")
    args = parser.parse_args()
    figures = Figures("bench_2d")
    if (args.ict / "FaceXModel").is_dir():
        from benchmarks.rendered_heads import (
            COLUMNS,
            OWN_MOTION_COLUMNS,
            PAIRS,
            known_answer_experiment,
            own_motion_warp,
        )
        from stages.datasets.ict_facekit import ICTFaceKit
        from stages.datasets.ict_photos import SIZE, RenderedHeads

        kit = ICTFaceKit(args.ict)
        heads = RenderedHeads(kit)  # each photo rendered once, for both tables at this size
        print("-- rendered ICT heads, A's expression onto B, against B's own render (rendered_heads.py):")
        figures.table(
            "rendered_known_answer",
            f"Rendered ICT FaceKit heads ({len(PAIRS)} pairs of 5 identities, {SIZE} x {SIZE}, landmarks "
            "exact): A's neutral -> expression mapped onto B's neutral, PSNR (dB) and SSIM of the luminance "
            "against B's own render of the expression, the mean and the worst over the pairs; `nothing`: "
            "B's neutral",
            COLUMNS,
        ).extend(known_answer_experiment(heads, ROOT / "docs" / "images" / "rendered_2d_worst.png"))
        figures.table(
            "rendered_own_motion",
            "Where the error lies: each of the 5 identities' neutral render warped by its own true motion "
            "(the model's face skin, projected) and changed in nothing else, face PSNR (dB) against its own "
            "render of the expression, the mean and the worst over the identities; beside it the neutral as "
            "it is. What a perfect correspondence gives before any appearance step, without the teeth and "
            "irises, which the skin does not carry",
            OWN_MOTION_COLUMNS,
        ).extend(own_motion_warp(heads))
        if args.full_size:
            # the same known answer at a photo's size: VTC's lead over ERI at 384 px need not hold there
            # (the London self-maps: 4.7 dB at 311 x 419, less at 1350 x 1350)
            large = 3 * SIZE
            print(f"-- the same at {large} x {large}, {LARGE_PAIRS} pairs, {', '.join(LARGE_EXPRESSIONS)}:")
            figures.table(
                f"rendered_known_answer_{large}",
                f"The rendered known answer at {large} x {large} (3 times the size; the first {LARGE_PAIRS} "
                f"pairs, {len(LARGE_EXPRESSIONS)} expressions): the same figures",
                COLUMNS,
            ).extend(
                known_answer_experiment(
                    RenderedHeads(kit, large), pairs=PAIRS[:LARGE_PAIRS], expressions=LARGE_EXPRESSIONS
                )
            )
    else:
        print(f"-- rendered ICT heads: skipped ({args.ict} holds no ICT FaceKit; see ../shared/data/README)")
    import stages.core.vtc

    factorize = stages.core.vtc.factorize_spd
    stages.core.vtc.factorize_spd = timed_factorization(factorize)
    figures.table(
        "lighting_synthetic",
        "Different lighting (synthetic; source side-lit, target front-lit), against the truth",
        ["method", "PSNR (dB)", "SSIM"],
    ).extend(lighting_experiment())
    pairs = [("001", "004"), ("004", "001"), ("002", "009"), ("012", "006")]
    figures.table(
        "cross_person_luminance",
        "Cross-person pairs (311 x 419): mean luminance change in the face over the warped target (0-1)",
        ["pair", "VTC", "ERI"],
    ).extend(save_sheets(args.london, pairs, args.sheets))
    figures.table(
        "cross_person_relit",
        "Cross-person pairs onto the target under a side light (1 to 1/4 across the face): the relit result "
        "against light x unlit result, and the share of the expression's luminance change carried",
        ["pair", "method", "PSNR (dB)", "SSIM", "carried, bright half", "carried, dark half",
         "light, bright half", "light, dark half"],
    ).extend(relit_target_experiment(args.london, pairs))  # fmt: skip
    iris_pairs = pairs + [("009", "002"), ("006", "012")]  # each person once a source, once a target
    figures.table(
        "cross_person_irises",
        "Cross-person pairs (311 x 419): the distance (px) from each iris MediaPipe's iris model finds on "
        "the result to the target's iris moved by the source's gaze change (the goal: 1.5), and that change",
        ["pair", "VTC right", "VTC left", "ERI right", "ERI left", "gaze change right", "gaze change left"],
    ).extend(iris_experiment(args.london, iris_pairs))
    sizes = [(311, 419)] + ([None] if args.full_size else [])
    for size in sizes:
        label = "1350 x 1350" if size is None else f"{size[0]} x {size[1]}"
        print(f"-- {label}: person: VTC psnr/ssim (time) | ERI psnr/ssim (time) | warp only psnr/ssim")
        key = label.replace(" x ", "x")
        score_rows = figures.table(
            f"self_map_scores_{key}",
            f"{label}: each person's smile onto their own neutral, PSNR (dB) / SSIM inside the face",
            ["person", "VTC PSNR", "VTC SSIM", "ERI PSNR", "ERI SSIM", "warp PSNR", "warp SSIM",
             "VTC given the exterior PSNR", "VTC given the exterior SSIM", "ERI unfiltered PSNR",
             "ERI unfiltered SSIM"],
        )  # fmt: skip
        time_rows = figures.table(
            f"self_map_times_{key}",
            f"{label}: time of each method's appearance step (s); VTC's solve = factor + back-substitution",
            ["person", "VTC", "VTC solve", "VTC factor", "VTC back-substitution", "ERI"],
        )
        diagnoses = ("vtc given the smile's exterior", "eri unfiltered")
        totals = {name: [] for name in ("vtc", "eri", "warp") + diagnoses}
        factored_systems.clear()
        for person in args.people:
            neutral = load(args.london / "neutral_front" / f"{person}_03.jpg", size)
            smile = load(args.london / "smiling_front" / f"{person}_08.jpg", size)
            try:
                n_marks, s_marks = detect_landmarks_2d(neutral, person), detect_landmarks_2d(smile, person)
            except ValueError as error:
                print(f"{person}: skipped ({error})")
                continue
            geometry = frame_geometry(neutral, n_marks, smile, s_marks, neutral, n_marks)
            row = []
            score_row, time_row = [person], [person]
            for name, method in (("vtc", vtc_appearance), ("eri", eri_appearance)):
                factoring.clear()
                solving.clear()
                start = time.perf_counter()
                result = method(geometry)
                elapsed = time.perf_counter() - start
                result = fill_openings(result, geometry)  # as the 2D stage writes it (analogy2d.analogy)
                psnr, ssim = scores(result, geometry.source_expressive, geometry.features)
                totals[name].append((psnr, ssim))
                factored = (
                    f", solve {sum(factoring) + sum(solving):.2f} s = factor {sum(factoring):.2f} s"
                    f" + back-substitution {sum(solving):.3f} s"
                    if factoring
                    else ""
                )
                row.append(f"{psnr:5.1f} dB / {ssim:.3f} ({elapsed:.2f} s{factored})")
                score_row += [round(psnr, 1), round(ssim, 3)]
                time_row.append(round(elapsed, 2))
                if name == "vtc":
                    time_row += [round(sum(factoring) + sum(solving), 2), round(sum(factoring), 2),
                                 round(sum(solving), 3)] if factoring else [None, None, None]  # fmt: skip
            psnr, ssim = scores(geometry.target_warped, geometry.source_expressive, geometry.features)
            totals["warp"].append((psnr, ssim))
            print(f"{person}: " + " | ".join(row) + f" | {psnr:5.1f} dB / {ssim:.3f}")
            score_row += [round(psnr, 1), round(ssim, 3)]
            # what each method loses on a self-map: VTC its boundary, ERI its filter
            given = vtc_appearance(geometry, exterior=geometry.source_expressive, source_margin=True)
            unfiltered = eri_appearance(geometry, blur=0)
            for name, result in zip(diagnoses, (given, unfiltered), strict=True):
                totals[name].append(scores(result, geometry.source_expressive, geometry.features))
            print("      VTC given the smile's exterior, the source's transforms everywhere: "
                  "{:5.1f} dB / {:.3f} | ERI unfiltered: {:5.1f} dB / {:.3f}".format(
                      *totals[diagnoses[0]][-1], *totals[diagnoses[1]][-1]))  # fmt: skip
            for name in diagnoses:
                score_row += [round(totals[name][-1][0], 1), round(totals[name][-1][1], 3)]
            score_rows.append(score_row)
            time_rows.append(time_row)
        means = {k: np.mean(v, axis=0) for k, v in totals.items() if v}
        print("mean: " + ", ".join(f"{k} {m[0]:.1f} dB / {m[1]:.3f}" for k, m in means.items()))
        figures.table(
            f"self_map_means_{key}", f"{label}: mean over the people", ["result", "PSNR (dB)", "SSIM"]
        ).extend([k, round(m[0], 1), round(m[1], 3)] for k, m in means.items())
        if factored_systems:
            unknowns, once, many = compare_solvers(factorize, factored_systems[0])
            figures.table(
                f"solvers_{key}",
                f"{label}: the first person's system, factor + one solve, median of 3",
                ["unknowns", "feral (s)", "cholespy (s)", "ratio"],
            ).append([unknowns, round(once, 2), round(many, 2), round(many / once, 1)])
    figures.write(args.out)


if __name__ == "__main__":
    main()
