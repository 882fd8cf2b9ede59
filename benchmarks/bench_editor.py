"""The landmark editor in headless Chromium: time to interactive, and a drag, save and rerun cycle.

    python benchmarks/bench_editor.py [--ict ../shared/data/ict-facekit] [--out FILE]

Time to interactive: from asking Chromium for the page until the editor says
it is ready (the mesh and its points drawn, a point can be dragged), for the
demo's target (3.6k vertices) and for ICT FaceKit's whole head (26,719
vertices, its model landmarks saved beside it). The cycle: on the demo's inputs
tree, already run once through the workflow (one pair, no pictures or
metrics), drag the nose tip 30 px, save, and rerun from the page until it says
done. Needs Debian's chromium and chromium-driver and selenium.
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
        before = saved.read_bytes()
        driver.get(f"{url}?item=targets/broad/neutral.obj")
        wait_for(driver, "return window.editor.ready")
        cycle = time.perf_counter()
        drag_point(driver, 30, 30)  # the nose tip
        driver.find_element("id", "save").click()
        wait_for(driver, "return document.getElementById('status').textContent.startsWith('saved')")
        saved_s = time.perf_counter() - cycle
        if saved.read_bytes() == before:
            raise SystemExit("the drag moved nothing: the cycle would time a rerun with no change")
        driver.find_element("id", "rerun").click()
        wait_for(driver, "return document.getElementById('rerun-status').textContent === 'done'", timeout=600)
        total = time.perf_counter() - cycle
        figures.number("drag_and_save_s", round(saved_s, 2))
        figures.number("drag_save_rerun_s", round(total, 1))
        log = max((work / ".snakemake" / "log").glob("*.snakemake.log"), key=lambda f: f.stat().st_mtime)
        ran = re.findall(r"^(?:local)?rule (\w+):", log.read_text(), re.M)
        figures.number("rerun_jobs", {rule: ran.count(rule) for rule in sorted(set(ran))})
        print(f"drag and save {saved_s:.2f} s; with the rerun of the demo pair {total:.1f} s")
    finally:
        driver.quit()
        httpd.shutdown()


if __name__ == "__main__":
    main()
