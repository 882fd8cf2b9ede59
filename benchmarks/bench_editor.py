"""The landmark editor in headless Chromium: time to interactive, and a drag, save and rerun cycle.

    python benchmarks/bench_editor.py [--ict ../shared/data/ict-facekit] [--out FILE]

Time to interactive: from asking Chromium for the page until the editor says
it is ready (the mesh and its points drawn, a point can be dragged), for the
demo's target (3.6k vertices) and for ICT FaceKit's whole head (26,719
vertices, its model landmarks saved beside it). The cycle: on the demo's inputs
tree, already run once through the workflow (one pair, no pictures or
metrics), drag the nose tip 30 px, save, and rerun from the page until it says
done; three times (right, back, right again), the median and the worst
reported. The first cycle starts as soon as the pages above are ready, while
the editor may still be reading its meshes and starting its spare Snakemakes;
the others after a pause of a few seconds. Needs Debian's chromium and
chromium-driver and selenium.
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import Figures, add_out_argument  # noqa: E402
from stages.core.landmarks import Landmarks, write_landmarks  # noqa: E402
from stages.core.mesh_io import write_mesh  # noqa: E402
from stages.datasets.demo import write_demo  # noqa: E402
from stages.datasets.ict_facekit import ICTFaceKit  # noqa: E402
from stages.landmark_editor import Editor, serve  # noqa: E402
from tests.browser import browser, drag_point, wait_for  # noqa: E402
from tests.test_landmark_editor import CONFIG  # noqa: E402
from tests.workflow_runs import snakemake  # noqa: E402

CYCLE_DRAGS = (30, -30, 30)  # px: each cycle moves the point, and so has a change to rerun
PAUSE_S = 3  # between cycles


def started(folder: Path, workdir: Path):
    editor = Editor(folder, workdir, CONFIG)
    httpd = serve(editor)
    editor.preload()  # as the command line does (the benchmark ends after it has read everything)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd, f"http://127.0.0.1:{httpd.server_address[1]}/{editor.token}/"


def interactive_seconds(driver, url: str) -> float:
    start = time.perf_counter()
    driver.get(url)
    wait_for(driver, "return window.editor.ready")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ict", type=Path, default=ROOT.parent / "shared" / "data" / "ict-facekit")
    add_out_argument(parser, "bench_editor")
    args = parser.parse_args()
    figures = Figures("bench_editor")
    with tempfile.TemporaryDirectory(prefix="bench_editor_") as scratch:
        measure(Path(scratch), args.ict, figures)
    figures.write(args.out)


def measure(work: Path, ict: Path, figures: Figures) -> None:
    """The first run, time to interactive and the drag, save and rerun cycle, in ``work``."""
    write_demo(work / "in", n_frames=2)
    kit = ICTFaceKit(ict)
    head = work / "in" / "targets" / "ict_head"
    head.mkdir()
    write_mesh(kit.neutral, head / "neutral.obj")
    write_landmarks(
        Landmarks(kit.neutral.vertices[kit.info["idx_to_landmark_verts"]]), head / "landmarks.json"
    )
    config = ["inputs=folders", "captures_dir=in/captures", "targets_dir=in/targets", *CONFIG]
    start = time.perf_counter()
    run = snakemake(work, config=config)
    assert run.returncode == 0, run.stderr[-2000:]
    figures.number("first_run_s", round(time.perf_counter() - start, 1))
    httpd, url = started(work / "in", work)
    driver = browser()
    try:
        interactive_seconds(driver, f"{url}?item=targets/broad/neutral.obj")  # Chromium's own start-up aside
        title = "Time to interactive (s): page asked for until the editor is ready"
        rows = figures.table("interactive", title, ["neutral", "vertices", "seconds"])
        for item, vertices in (("targets/broad/neutral.obj", 3584), ("targets/ict_head/neutral.obj", 26719)):
            rows.append([item, vertices, round(interactive_seconds(driver, f"{url}?item={item}"), 2)])
            print(f"{item}: interactive in {rows[-1][2]} s")
        saved = work / "in" / "targets" / "broad" / "landmarks.json"
        driver.get(f"{url}?item=targets/broad/neutral.obj")
        wait_for(driver, "return window.editor.ready")
        title = "Drag, save and rerun cycles (s): the nose tip dragged 30 px, saved, the demo pair rerun"
        columns = ["cycle", "drag and save", "drag, save and rerun", "jobs run"]
        cycles = figures.table("cycles", title, columns)
        for cycle, pixels in enumerate(CYCLE_DRAGS, start=1):
            saved_s, total_s, ran = one_cycle(driver, work, saved, pixels)
            cycles.append([cycle, round(saved_s, 2), round(total_s, 1), sum(ran.values())])
            print(f"cycle {cycle}: drag and save {saved_s:.2f} s, and rerun {total_s:.1f} s")
        totals = sorted(row[2] for row in cycles)
        figures.number("drag_save_rerun_s: median", totals[len(totals) // 2])
        figures.number("drag_save_rerun_s: worst", totals[-1])
        figures.number("rerun_jobs (each cycle)", ran)
    finally:
        driver.quit()
        httpd.shutdown()


def one_cycle(driver, work: Path, saved: Path, pixels: int) -> tuple[float, float, dict]:
    """Drag the nose tip ``pixels`` to the right, save, rerun from the page until done: the seconds to
    saved, to done, and the jobs the rerun ran (rule: count, from Snakemake's newest log)."""
    before = saved.read_bytes()
    start = time.perf_counter()
    drag_point(driver, 30, pixels)  # the nose tip
    driver.find_element("id", "save").click()
    wait_for(driver, "return document.getElementById('status').textContent.startsWith('saved')")
    saved_s = time.perf_counter() - start
    if saved.read_bytes() == before:
        raise SystemExit("the drag moved nothing: the cycle would time a rerun with no change")
    driver.execute_script("document.getElementById('rerun-status').textContent = ''")
    driver.find_element("id", "rerun").click()
    wait_for(driver, "return document.getElementById('rerun-status').textContent === 'done'", timeout=600)
    total_s = time.perf_counter() - start
    log = max((work / ".snakemake" / "log").glob("*.snakemake.log"), key=lambda f: f.stat().st_mtime)
    ran = re.findall(r"^(?:local)?rule (\w+):", log.read_text(), re.M)
    # Not part of the cycle: the page's dry run once the rerun is done (nothing left to do), and a
    # user's pause, in which the editor has its spare Snakemakes ready again (started after each run).
    wait_for(driver, "return document.getElementById('dry-run').textContent.startsWith('nothing')")
    time.sleep(PAUSE_S)
    return saved_s, total_s, {rule: ran.count(rule) for rule in sorted(set(ran))}


if __name__ == "__main__":
    main()
