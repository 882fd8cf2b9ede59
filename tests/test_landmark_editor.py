"""The landmark editor: in a real browser (headless Chromium, Selenium), and its server's promises.

The browser tests need Debian's chromium and chromium-driver and the selenium package
(pip install -e .[dev]); they skip with the reason where those are missing.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

from stages.core.landmarks import read_landmarks
from stages.core.mesh_io import read_mesh
from stages.datasets.demo import write_demo
from stages.landmark_editor import Editor, WarmSnakemake, serve
from tests.browser import browser, drag_point, wait_for
from tests.workflow_runs import snakemake

CONFIG = ["pairs=[{capture: actor, target: broad}]", "pictures=false", "metrics=false"]
TARGET = "targets/broad/neutral.obj"


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """The demo's inputs tree, run once through the workflow (so that a rerun redoes only an edit)."""
    work = tmp_path_factory.mktemp("editor")
    write_demo(work / "in", n_frames=2)
    shutil.rmtree(work / "in" / "captures" / "actor" / "shapes")  # landmarks are the subject, not the rig
    run = snakemake(
        work, config=["inputs=folders", "captures_dir=in/captures", "targets_dir=in/targets", *CONFIG]
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return work


@pytest.fixture()
def server(workspace):
    editor = Editor(workspace / "in", workspace, CONFIG)
    httpd = serve(editor)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{httpd.server_address[1]}/{editor.token}/"
    yield editor, base
    httpd.shutdown()
    httpd.server_close()
    editor.runs.stop()


def request(url: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(
            urllib.request.Request(url, data=body, headers=headers or {}), timeout=60
        ) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def post(url: str, value) -> tuple[int, dict]:
    status, body = request(url, json.dumps(value).encode(), {"Content-Type": "application/json"})
    return status, json.loads(body)


# -- the server's promises ------------------------------------------------------------------------------


def test_it_listens_on_loopback_only_and_wants_its_token_on_every_request(server):
    editor, base = server
    host = base.split("//")[1].split(":")[0]
    assert host == "127.0.0.1"
    root = base.rsplit("/", 2)[0]
    assert request(f"{root}/api/items")[0] == 403  # no token
    assert request(f"{root}/not-the-token/api/items")[0] == 403
    assert request(f"{root}/not-the-token/index.html")[0] == 403
    status, body = request(f"{base}api/items")
    assert status == 200
    assert set(json.loads(body)["items"]) == {
        "captures/actor/neutral.obj",
        TARGET,
        "targets/narrow/neutral.ply",
    }


def test_no_request_reaches_outside_its_folder(server, workspace, tmp_path):
    editor, base = server
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    shutil.copy(workspace / "in" / "targets" / "broad" / "neutral.obj", outside / "neutral.obj")
    (workspace / "in" / "targets" / "evil").symlink_to(outside, target_is_directory=True)
    try:
        for item in ["../in/targets/broad/neutral.obj", "targets/../../in/targets/broad/neutral.obj",
                     str(workspace / "in" / TARGET), "/etc/passwd", "targets/evil/neutral.obj"]:  # fmt: skip
            status, _ = request(f"{base}api/face?item={urllib.request.quote(item)}")
            assert status == 403, item
            status, _ = post(f"{base}api/save", {"item": item, "landmarks": {}})
            assert status == 403, item
        assert "targets/evil/neutral.obj" not in json.loads(request(f"{base}api/items")[1])["items"]
        assert not (outside / "landmarks.json").exists()
        assert request(f"{base}api/picture?name=../../in/{TARGET}")[0] == 403
        assert request(f"{base}api/face?item=targets/broad/landmarks.json")[0] == 404  # not a neutral
    finally:
        (workspace / "in" / "targets" / "evil").unlink()


def test_a_malformed_request_gets_a_4xx_and_changes_nothing(server, workspace):
    _, base = server
    saved = workspace / "in" / "targets" / "broad" / "landmarks.json"
    before = saved.read_bytes()
    json_headers = {"Content-Type": "application/json"}
    assert request(f"{base}api/save", b"{not json", json_headers)[0] == 400
    assert request(f"{base}api/save", b"[1, 2]", json_headers)[0] == 400
    assert request(f"{base}api/save", b"", json_headers)[0] == 400
    landmarks = json.loads(before)
    landmarks["points"] = landmarks["points"][:67]
    status, answer = post(f"{base}api/save", {"item": TARGET, "landmarks": landmarks})
    assert status == 422 and "needs 68 points" in answer["error"]
    landmarks = json.loads(before)
    landmarks["points"][3][0] = "far"
    assert post(f"{base}api/save", {"item": TARGET, "landmarks": landmarks})[0] in (400, 422)
    assert post(f"{base}api/cast", {"item": TARGET, "origin": [0, 0], "direction": [0, 0, -1]})[0] == 400
    assert post(f"{base}api/nowhere", {"item": TARGET})[0] == 404
    assert saved.read_bytes() == before
    assert not saved.with_name("landmarks.json.bak").exists()


def test_saving_writes_the_schema_and_keeps_the_previous_file(server, workspace):
    _, base = server
    saved = workspace / "in" / "captures" / "actor" / "landmarks.json"
    before = saved.read_bytes()
    landmarks = json.loads(before)
    landmarks["points"][30][2] += 0.01
    try:
        status, answer = post(
            f"{base}api/save", {"item": "captures/actor/neutral.obj", "landmarks": landmarks}
        )
        assert status == 200 and answer == {"saved": "landmarks.json", "backup": "landmarks.json.bak"}
        assert saved.with_name("landmarks.json.bak").read_bytes() == before
        np.testing.assert_allclose(read_landmarks(saved).points, landmarks["points"])
    finally:
        saved.write_bytes(before)
        saved.with_name("landmarks.json.bak").unlink()


def test_the_ray_under_the_pointer_lands_on_the_surface(server, workspace):
    _, base = server
    mesh = read_mesh(workspace / "in" / TARGET)
    centre = mesh.vertices.mean(0)
    status, answer = post(f"{base}api/cast", {"item": TARGET, "origin": [centre[0], centre[1], 100.0],
                                              "direction": [0, 0, -1]})  # fmt: skip
    assert status == 200
    point = np.array(answer["point"])
    assert abs(point[0] - centre[0]) < 1e-5 and point[2] > centre[2]  # the front of the face
    assert post(f"{base}api/cast", {"item": TARGET, "origin": [500, 0, 100], "direction": [0, 0, -1]})[1] == {
        "point": None
    }


def test_ctrl_c_stops_it_cleanly(workspace):
    # started as from a terminal: a shell's background job (a CI runner's) ignores Ctrl-C, and a child
    # inherits an ignored signal, so the editor would never see it
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = subprocess.Popen([sys.executable, "-m", "stages.landmark_editor", str(workspace / "in")],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)
    line = process.stdout.readline()
    assert "landmark editor for" in line and "http://127.0.0.1:" in line, line
    deadline = time.monotonic() + 30
    while len(spares := children_of(process.pid)) < WarmSnakemake.SPARES and time.monotonic() < deadline:
        time.sleep(0.1)
    assert len(spares) == WarmSnakemake.SPARES  # Snakemake started ahead for the tree's reruns
    # its reader done: every neutral read and ray-cast (the PLY by pymeshlab) in the reader's thread,
    # which once made every exit abort (a mesh library used first there left the heap corrupt)
    wait_until_idle(process.pid)
    process.send_signal(signal.SIGINT)
    code = process.wait(timeout=30)  # it finishes the file its reader is in (a whole head, on a busy machine)
    said, complained = process.stdout.read(), process.stderr.read()
    assert code == 0 and "stopped" in said and "malloc" not in complained, (code, said, complained[-2000:])
    assert not any(alive(pid) for pid in spares)  # stopped with it, not left behind


def wait_until_idle(pid: int, still_s: float = 1.0, timeout_s: float = 60) -> None:
    """Until the process's CPU time (Linux's /proc) has not grown for ``still_s``."""

    def cpu_ticks() -> int:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])  # utime, stime

    deadline, last, since = time.monotonic() + timeout_s, cpu_ticks(), time.monotonic()
    while time.monotonic() - since < still_s:
        assert time.monotonic() < deadline, f"process {pid} still busy after {timeout_s} s"
        time.sleep(0.1)
        if (now := cpu_ticks()) != last:
            last, since = now, time.monotonic()


def children_of(pid: int) -> list[int]:
    """The live processes whose parent is ``pid`` (Linux's /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # it ended while listed
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_reruns_run_in_a_snakemake_started_ahead_that_stops_with_the_editor():
    runs = WarmSnakemake()
    runs.prepare()
    spares = runs.waiting()
    assert len(spares) == WarmSnakemake.SPARES
    done = runs.run(["--version"], timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == version("snakemake"), done
    assert not alive(spares[0])  # it ran the command line: one process per run, as from a terminal
    again = runs.waiting()
    assert len(again) == WarmSnakemake.SPARES and spares[1] in again  # topped up once nothing runs
    wrong = runs.run(["--no-such-option"], timeout=120)  # a failure says so, as from a terminal
    assert wrong.returncode == 2 and "unrecognized arguments: --no-such-option" in wrong.stderr, wrong
    again = runs.waiting()
    runs.stop()
    assert runs.waiting() == [] and not any(alive(pid) for pid in again)
    runs.prepare()
    assert runs.waiting() == []  # a stopped editor starts none


# -- in a real browser --------------------------------------------------------------------------------


def test_a_dragged_point_slides_on_the_surface_is_saved_drawn_where_saved_and_rerun(server, workspace):
    _, base = server
    saved = workspace / "in" / "targets" / "broad" / "landmarks.json"
    before = saved.read_bytes()
    driver = browser()
    try:
        driver.get(f"{base}?item={TARGET}")
        wait_for(driver, "return window.editor.ready")
        assert (
            driver.execute_script("return document.getElementById('status').textContent")
            == "landmarks.json as saved"
        )
        # the dry run of an unchanged tree: nothing to do (the editor spells the tree as the run did)
        nothing = wait_for(driver, "return document.querySelector('#dry-run li')?.textContent")
        assert nothing.startswith("nothing"), nothing
        drag_point(driver, 30, 30)  # the nose tip, 30 px to the subject's left
        moved = np.array(driver.execute_script("return window.editor.points.values[30]"))
        original = read_landmarks(saved).points[30]
        assert np.linalg.norm(moved - original) > 0.1  # it moved...
        mesh = read_mesh(workspace / "in" / TARGET)
        from stages.core.landmarks import closest_points

        on_surface = closest_points(mesh, moved[None])[0][0]
        assert np.linalg.norm(on_surface - moved) < 1e-4  # ...on the surface
        driver.find_element("id", "save").click()
        wait_for(driver, "return document.getElementById('status').textContent.startsWith('saved')")
        np.testing.assert_allclose(read_landmarks(saved).points[30], moved, atol=1e-6)
        assert saved.with_name("landmarks.json.bak").read_bytes() == before
        # what a rerun would do: that target's landmarks and what follows from them
        listed = "[...document.querySelectorAll('#dry-run li')].map(li => li.dataset.rule)"
        rules = wait_for(driver, f"const r = {listed};"
                                 " return r.includes('target_landmarks') ? r : null")  # fmt: skip
        assert {"target_landmarks", "correspondence", "transfer"} <= set(rules)
        assert not {"check_frames", "source_landmarks"} & set(rules)  # the capture's own
        # the moved point is drawn where it was saved: its colour (nose: yellow) at its place on screen
        x, y = driver.execute_script("return window.editor.screenOf(30)")
        shot = workspace / "editor.png"
        driver.save_screenshot(str(shot))
        from stages.core.image_io import read_image

        pixels = read_image(shot)[0]
        r, g, b = pixels[round(y), round(x), :3].astype(float) / (255 if pixels.dtype == np.uint8 else 1)
        assert r > 0.8 and g > 0.7 and b < 0.4, (r, g, b)
        started = time.monotonic()
        driver.find_element("id", "rerun").click()
        wait_for(driver, "return document.getElementById('rerun-status').textContent === 'done'", timeout=300)
        rerun_s = time.monotonic() - started
        wait_for(
            driver, "const img = document.querySelector('#pictures img'); return img && img.naturalWidth > 0"
        )
        used = read_landmarks(workspace / "results" / "targets" / "broad" / "landmarks.json")
        assert used.points[30][0] == pytest.approx(moved[0], abs=1e-4)
        print(f"rerun of the demo pair from the editor: {rerun_s:.1f} s")
    finally:
        driver.quit()
        saved.write_bytes(before)
        if saved.with_name("landmarks.json.bak").exists():
            saved.with_name("landmarks.json.bak").unlink()
        os.utime(saved)
