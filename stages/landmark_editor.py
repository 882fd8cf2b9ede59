"""The landmark editor: adjust a neutral's feature points in a browser, save them, see what a rerun redoes.

    python -m stages.landmark_editor FOLDER [--port 0] [--workdir DIR] [--config KEY=VALUE ...]

FOLDER is a capture or target folder (one ``neutral.<ext>``), a captures or
targets folder, or a whole inputs tree (``captures/`` and ``targets/``). The
editor serves a page on 127.0.0.1 only, on a free port, at a URL holding a
random token that every request must carry, and prints that URL. The page
shows each neutral with its 68 iBUG points and the named extras, coloured by
group; a mesh in an interactive three.js view (orbit, zoom; three.js is
vendored in stages/editor_web/vendor/three, nothing comes from a CDN), a photo
as it is. Dragging a point on a mesh slides it on the surface: the page sends
the ray under the pointer and the server casts it with Open3D, as the
landmarks stage does. Undo, redo, reset one point or all to the automatic
result (landmark detection), and a mirror mode that moves a point's symmetric
partner too.

Save writes ``landmarks.json`` beside the neutral in the documented schema,
atomically, keeping the previous file as ``landmarks.json.bak``. With an
inputs tree the page lists what a rerun would recompute (``snakemake
--dry-run`` in ``--workdir``, the working directory of your runs, with
``inputs=folders`` and the tree's folders) and runs it on request, then shows
the pair's updated landmark picture.

Only files inside FOLDER are read or written: a request naming a path outside
it (``..``, an absolute path, a symlink leading out) is refused, and a
malformed request gets a 4xx answer and changes nothing. Ctrl-C stops it.
"""

from __future__ import annotations

import argparse
import json
import re
import secrets
import shutil
import subprocess
import sys
import threading
from functools import cached_property
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import numpy as np

from stages.core.files import write_text_atomically
from stages.core.landmarks import LandmarkError, Landmarks, parse_landmarks, ray_casting_scene, read_landmarks
from stages.core.mesh_io import MeshError, read_mesh

WEB = Path(__file__).resolve().parent / "editor_web"
STATIC = {  # what the page may load, and its type: nothing else is served
    "index.html": "text/html; charset=utf-8",
    "editor.js": "text/javascript; charset=utf-8",
    "editor.css": "text/css; charset=utf-8",
    "vendor/three/three.module.js": "text/javascript; charset=utf-8",
    "vendor/three/three.core.js": "text/javascript; charset=utf-8",
    "vendor/three/OrbitControls.js": "text/javascript; charset=utf-8",
}
MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl")
PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")
GROUPS = [  # iBUG 68 ranges by the paper's groups, for colouring and naming
    ("jaw", 0, 17), ("brows", 17, 27), ("nose", 27, 36), ("eyes", 36, 48), ("mouth", 48, 68),
]  # fmt: skip
EXTRA_GROUPS = {"forehead": "forehead", "cheek_left": "cheeks", "cheek_right": "cheeks", "iris_left": "eyes",
                "iris_right": "eyes"}  # fmt: skip
MAX_BODY = 1 << 20  # a landmarks file is a few kB: anything bigger is not one


class RequestError(ValueError):
    """A request that cannot be served as asked; ``status`` says how it is answered."""

    def __init__(self, message: str, status: HTTPStatus = HTTPStatus.BAD_REQUEST):
        super().__init__(message)
        self.status = status


def mirror_pairs() -> list[int]:
    """Each iBUG point's symmetric partner (itself on the midline)."""
    partner = list(range(68))
    pairs = [(i, 16 - i) for i in range(8)] + [(17 + i, 26 - i) for i in range(5)]
    pairs += [(31, 35), (32, 34), (36, 45), (37, 44), (38, 43), (39, 42), (40, 47), (41, 46)]
    pairs += [(48, 54), (49, 53), (50, 52), (60, 64), (61, 63), (67, 65), (59, 55), (58, 56)]
    for a, b in pairs:
        partner[a], partner[b] = b, a
    return partner


NEUTRAL_DEPTH = 3  # a neutral in the folder itself, a capture or target folder, or an inputs tree


def is_neutral_name(path: Path) -> bool:
    return path.stem == "neutral" and path.suffix.lower() in MESH_SUFFIXES + PHOTO_SUFFIXES


class Workspace:
    """The folder the editor was given: its neutrals, and the only place it reads or writes."""

    def __init__(self, folder: Path):
        self.root = folder.resolve()
        if not self.root.is_dir():
            raise RequestError(f"{folder} is not a folder")

    def neutrals(self) -> list[Path]:
        found = [p for depth in ("", "*/", "*/*/") for p in self.root.glob(f"{depth}neutral.*")]
        return sorted({p.resolve() for p in found if is_neutral_name(p) and self.inside(p)})

    def inside(self, path: Path) -> bool:
        try:
            path.resolve().relative_to(self.root)
        except ValueError:
            return False
        return True

    def neutral(self, item: str) -> Path:
        """The neutral a request names (relative to the root), or a refusal."""
        if not isinstance(item, str) or not item or "\\" in item or "\x00" in item:
            raise RequestError("name a neutral by its path relative to the editor's folder")
        if item.startswith("/") or re.match(r"^[A-Za-z]:", item) or ".." in Path(item).parts:
            raise RequestError(f"{item!r}: only paths inside the editor's folder", HTTPStatus.FORBIDDEN)
        path = self.root / item
        if not self.inside(path):  # a symlink leading out
            raise RequestError(f"{item!r} leads outside the editor's folder", HTTPStatus.FORBIDDEN)
        # what neutrals() lists, checked on this one path: a drag asks once per pointer move
        if len(Path(item).parts) > NEUTRAL_DEPTH or not is_neutral_name(path) or not path.is_file():
            raise RequestError(f"{item!r} is not a neutral in the editor's folder", HTTPStatus.NOT_FOUND)
        return path

    def name(self, path: Path) -> str:
        return path.relative_to(self.root).as_posix()

    def inputs_tree(self) -> tuple[Path, Path] | None:
        captures, targets = self.root / "captures", self.root / "targets"
        return (captures, targets) if captures.is_dir() and targets.is_dir() else None


class Face:
    """One neutral: its mesh (ray casting) or photo, its saved and automatic landmarks."""

    def __init__(self, path: Path):
        self.path = path
        self.photo = path.suffix.lower() in PHOTO_SUFFIXES
        self.lock = threading.Lock()

    @cached_property
    def mesh(self):
        return read_mesh(self.path)

    @cached_property
    def triangles(self) -> np.ndarray:
        return self.mesh.triangles()

    def geometry(self, what: str) -> bytes:
        """Little-endian float32 vertices (x, y, z each) or uint32 triangle corners, for the page."""
        if self.photo or what not in ("vertices", "triangles"):
            raise RequestError("geometry is vertices or triangles, of a mesh")
        if what == "vertices":
            return self.mesh.vertices.astype("<f4").tobytes()
        return self.triangles.astype("<u4").tobytes()

    @cached_property
    def scene(self):
        return ray_casting_scene(self.mesh)

    @cached_property
    def rgb(self) -> np.ndarray:
        from stages.core.image_io import read_image

        return read_image(self.path)[0]

    @property
    def landmarks_file(self) -> Path:
        return self.path.with_name("landmarks.json")

    def saved(self) -> Landmarks | None:
        if not self.landmarks_file.is_file():
            return None
        return read_landmarks(self.landmarks_file, dims=2 if self.photo else 3)

    @cached_property
    def automatic(self) -> Landmarks:
        """The detector's points (what "reset" goes back to)."""
        if self.photo:
            from stages.core.photo_landmarks import detect_landmarks_2d

            return detect_landmarks_2d(self.rgb, str(self.path))
        from stages.core.mesh_landmarks import detect_landmarks

        return detect_landmarks(self.mesh)

    def cast(self, origin, direction) -> list[float] | None:
        """Where a ray from the page first meets the surface, or None."""
        from stages.core.open3d_lite import o3d

        ray = np.concatenate([origin, direction]).astype(np.float32)[None]
        hit = self.scene.cast_rays(o3d.core.Tensor(ray))["t_hit"].numpy()[0]
        if not np.isfinite(hit):
            return None
        return (np.asarray(origin) + float(hit) * np.asarray(direction)).tolist()

    def closest(self, point) -> list[float]:
        from stages.core.open3d_lite import o3d

        query = o3d.core.Tensor(np.asarray(point, dtype=np.float32)[None])
        return self.scene.compute_closest_points(query)["points"].numpy()[0].astype(float).tolist()

    def description(self) -> dict:
        """What the page needs to draw the face: geometry (base64 arrays) or photo size, and its points."""
        with self.lock:
            saved = self.saved()
            out = {"photo": self.photo, "saved": saved is not None, "mirror": mirror_pairs()}
            out |= {"groups": GROUPS, "extra_groups": EXTRA_GROUPS}
            if self.photo:
                out |= {"width": int(self.rgb.shape[1]), "height": int(self.rgb.shape[0])}
            else:  # the geometry comes apart, as binary (api/geometry): a JSON string of it is slow to decode
                out |= {"vertices": self.mesh.n_vertices, "triangles": len(self.triangles)}
            landmarks = saved if saved is not None else self.automatic
            out["landmarks"] = landmarks.to_json()
            return out

    def save(self, data) -> dict:
        """Check the points against the schema, then write landmarks.json atomically, keeping a backup."""
        landmarks = parse_landmarks(data, 2 if self.photo else 3, "the saved landmarks")
        with self.lock:
            backup = None
            if self.landmarks_file.is_file():
                backup = self.landmarks_file.with_name("landmarks.json.bak")
                shutil.copy2(self.landmarks_file, backup)
            write_text_atomically(self.landmarks_file, json.dumps(landmarks.to_json(), indent=1) + "\n")
        return {"saved": str(self.landmarks_file.name), "backup": backup.name if backup else None}


# What a warm Python runs: Snakemake imported, it waits for one command line (JSON, one line) and runs it.
# Beyond its command line's imports it primes what a run would load first: the plugin registries that
# building the argument parser fills (a slurm executor plugin alone 0.6 s) and smart_open, which its
# source cache imports on the first Snakefile it opens (0.3 s). The demo pair's no-op in such a process:
# 0.74 s, against 1.2 s with the command line's imports alone and 2.0-2.5 s from scratch.
# Once the run is over, the process runs its exit handlers (logging's flush, temporary folders' cleanup)
# and ends without waiting for its threads or the interpreter's teardown (0.7 s). The threads: Snakemake's
# job rate limiter leaves timers behind that wake its finished scheduler a second later (0.8-1.0 s of a
# rerun); the workflow makes them daemon threads too (stages/core/snakemake_exit.py), but a Snakemake
# that renamed what it replaces would wait for them again.
WARM_SNAKEMAKE = """
import atexit, json, os, sys
from snakemake.cli import main
try:  # what a run loads first; where a Snakemake has moved one, the run loads it itself
    import smart_open
    import snakemake.persistence, snakemake.scheduling.job_scheduler
    from snakemake.cli import get_argument_parser
    get_argument_parser()
except (ImportError, AttributeError):
    pass
line = sys.stdin.readline()
if not line:
    sys.exit(0)  # the editor stopped without a run for it
sys.argv = ["snakemake", *json.loads(line)]
try:
    main(sys.argv[1:])
    code = 0
except SystemExit as done:
    code = done.code if isinstance(done.code, int) else (0 if done.code is None else 1)
atexit._run_exitfuncs()
sys.stdout.flush()
sys.stderr.flush()
os._exit(code)
"""


class WarmSnakemake:
    """Snakemake command lines, each run by a fresh Python that imported Snakemake before it was asked.

    Starting Snakemake costs a run 1.3-1.8 s of its 2.0-2.5 s no-op (the demo pair, this machine's 2
    cores), which a page's dry run and its rerun each waited for. SPARES processes start it ahead: a save's
    dry run and a rerun clicked while it runs take one each. They are started when the editor opens and
    when no run is left running (not during one: its jobs want the cores). Each run still has a process of
    its own, as from the command line."""

    SPARES = 2

    def __init__(self):
        self._lock = threading.Lock()
        self._spares: list[subprocess.Popen] = []
        self._running = 0
        self._stopped = False

    @staticmethod
    def _started() -> subprocess.Popen:
        pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
        return subprocess.Popen([sys.executable, "-c", WARM_SNAKEMAKE], text=True, **pipes)

    def prepare(self) -> None:
        """Start spares up to SPARES, unless a run is running."""
        with self._lock:
            while len(self._spares) < self.SPARES and not self._running and not self._stopped:
                self._spares.append(self._started())

    def run(self, args: list[str], timeout: float) -> subprocess.CompletedProcess:
        with self._lock:
            self._running += 1
            ready = [p for p in self._spares if p.poll() is None]  # (one that died is dropped)
            process = ready.pop(0) if ready else None
            self._spares = ready
        try:
            process = process or self._started()
            try:
                out, err = process.communicate(json.dumps(args) + "\n", timeout=timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.communicate()
                raise
        finally:
            with self._lock:
                self._running -= 1
            self.prepare()
        return subprocess.CompletedProcess(["snakemake", *args], process.returncode, out, err)

    def waiting(self) -> list[int]:
        """The process ids of the spares started ahead."""
        with self._lock:
            return [process.pid for process in self._spares]

    def stop(self) -> None:
        with self._lock:
            self._stopped = True
            spares, self._spares = self._spares, []
        for process in spares:
            process.communicate("")  # an empty line: it exits without running anything


class Editor:
    """The server's state: the workspace, its faces, the token, and how reruns are run."""

    def __init__(self, folder: Path, workdir: Path | None = None, config: list[str] | None = None):
        self.workspace = Workspace(folder)
        self.token = secrets.token_urlsafe(18)
        self.workdir = (workdir or Path.cwd()).resolve()
        self.config = list(config or [])
        self.faces: dict[Path, Face] = {}
        self.rerun_lock = threading.Lock()
        self.stopping = threading.Event()
        self.runs = WarmSnakemake()

    def preload(self) -> threading.Thread:
        """Read every neutral in the background, so that the page opens and drags each one without waiting;
        with an inputs tree, have Snakemake imported for the first dry run too."""
        if self.workspace.inputs_tree() is not None:
            self.runs.prepare()
        faces = [self.faces.setdefault(path, Face(path)) for path in self.workspace.neutrals()]
        if not all(face.photo for face in faces):
            # pymeshlab is imported here, in the caller's (the main) thread. Used first in another thread
            # (the reader below, or a request's: a PLY that the plain reader does not take), it left the
            # heap corrupt, and the interpreter aborted at exit with "malloc_consolidate(): unaligned
            # fastbin chunk detected" (pymeshlab 2025.7; every time on the demo's inputs tree, never with
            # this import)
            import pymeshlab  # noqa: F401

        def read_all():
            for face in faces:
                if self.stopping.is_set():
                    return
                try:
                    # a mesh's ray-casting scene too: the first drag step would wait for it otherwise
                    _ = face.rgb if face.photo else (face.triangles, face.scene)
                except (MeshError, OSError, ValueError):
                    pass  # opening it will say what is wrong

        # not a daemon: a reader stopped inside its C++ mesh library aborts the interpreter at exit, so
        # the command line waits for it (it stops between files once told)
        thread = threading.Thread(target=read_all)
        thread.start()
        return thread

    def face(self, item: str) -> Face:
        path = self.workspace.neutral(item)
        return self.faces.setdefault(path.resolve(), Face(path))

    def snakemake(self, *args: str) -> subprocess.CompletedProcess:
        tree = self.workspace.inputs_tree()
        if tree is None:
            raise RequestError("reruns need an inputs tree (a folder holding captures/ and targets/)")
        snakefile = Path(__file__).resolve().parents[1] / "Snakefile"
        captures, targets = (self.spelt(folder) for folder in tree)
        config = ["inputs=folders", f"captures_dir={captures}", f"targets_dir={targets}", *self.config]
        command = ["-s", str(snakefile), "-d", str(self.workdir), *args, "--config", *config]
        return self.runs.run(command, timeout=1800)

    def spelt(self, folder: Path) -> str:
        """A folder as a run in the working directory most likely named it: relative where it is inside.
        Snakemake reruns a job whose inputs are spelt otherwise than last time ("set of input files has
        changed"), so an absolute path here would redo every job of a tree first run as ``in/captures``."""
        folder = folder.resolve()
        inside = folder.is_relative_to(self.workdir)
        return folder.relative_to(self.workdir).as_posix() if inside else str(folder)

    def dry_run(self) -> dict:
        run = self.snakemake("--dry-run", "--cores", "2")
        text = run.stdout + run.stderr
        if run.returncode != 0:
            return {"ok": False, "jobs": {}, "log": text[-3000:]}
        jobs = {}
        if "Job stats:" in text:
            table = text.split("Job stats:")[1].split("total")[0]
            jobs = {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", table, re.M)}
        return {"ok": True, "jobs": jobs, "log": ""}

    def rerun(self, item: str) -> dict:
        face = self.face(item)
        with self.rerun_lock:
            run = self.snakemake("--cores", "2")
        pictures = self.pictures(face)
        return {"ok": run.returncode == 0, "log": (run.stdout + run.stderr)[-3000:], "pictures": pictures}

    def pictures(self, face: Face) -> list[str]:
        """This neutral's landmark picture: results/<capture>/landmarks.png or
        results/targets/<target>/landmarks.png (one for all the pairs it is in)."""
        results = self.workdir / self.results_dir()
        folder = face.path.parent
        side = results if folder.parent.name == "captures" else results / "targets"
        picture = side / folder.name / "landmarks.png"
        return [picture.relative_to(results).as_posix()] if picture.is_file() else []

    def results_dir(self) -> str:
        given = [c.split("=", 1)[1] for c in self.config if c.startswith("results_dir=")]
        return given[-1] if given else "results"

    def picture(self, name: str) -> bytes:
        results = (self.workdir / self.results_dir()).resolve()
        path = (results / name).resolve()
        if ".." in Path(name).parts or not path.is_relative_to(results) or path.suffix != ".png":
            raise RequestError(f"{name!r}: not a result picture", HTTPStatus.FORBIDDEN)
        if not path.is_file():
            raise RequestError(f"{name!r}: no such picture", HTTPStatus.NOT_FOUND)
        return path.read_bytes()


def photo_png(face: Face) -> bytes:
    """The photo as 8-bit PNG, which every browser shows (a TIFF or EXR would not be)."""
    import cv2

    rgb = face.rgb
    if rgb.dtype != np.uint8:
        rgb = np.clip(rgb * (255.0 if rgb.dtype.kind == "f" else 255.0 / np.iinfo(rgb.dtype).max), 0, 255)
    image = np.asarray(rgb, dtype=np.uint8)
    if image.ndim == 3:
        image = cv2.cvtColor(image[..., :3], cv2.COLOR_RGB2BGR)
    return cv2.imencode(".png", image)[1].tobytes()


def handler_for(editor: Editor):
    class Handler(BaseHTTPRequestHandler):
        server_version = "landmark-editor"

        def log_message(self, format, *args):  # quiet: the terminal shows the URL and errors only
            return

        def answer(self, status: HTTPStatus, body: bytes, kind: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            try:
                self.wfile.write(body)
            except (BrokenPipeError, ConnectionResetError):  # the page went away (closed, reloaded)
                pass

        def answer_json(self, value, status: HTTPStatus = HTTPStatus.OK) -> None:
            self.answer(status, json.dumps(value).encode(), "application/json")

        def route(self) -> tuple[str, dict]:
            """The path after /<token>/ and the query; a wrong or missing token is refused."""
            url = urlparse(self.path)
            prefix = f"/{editor.token}/"
            if not secrets.compare_digest((url.path + "/")[: len(prefix)], prefix):
                raise RequestError("forbidden: the editor's URL carries its token", HTTPStatus.FORBIDDEN)
            return url.path[len(prefix) :], {k: v[-1] for k, v in parse_qs(url.query).items()}

        def body(self) -> dict:
            try:
                length = int(self.headers.get("Content-Length", "0"))
            except ValueError:
                raise RequestError("Content-Length is not a number") from None
            if length <= 0 or length > MAX_BODY:
                raise RequestError("a JSON body of at most 1 MiB is expected")
            try:
                data = json.loads(self.rfile.read(length))
            except (json.JSONDecodeError, UnicodeDecodeError) as error:
                raise RequestError(f"the body is not JSON ({error})") from None
            if not isinstance(data, dict):
                raise RequestError("the body must be a JSON object")
            return data

        def serve(self, method: str) -> None:
            try:
                path, query = self.route()
                if method == "GET":
                    self.get(path, query)
                else:
                    self.post(path, self.body())
            except RequestError as error:
                self.answer_json({"error": str(error)}, error.status)
            except (LandmarkError, MeshError) as error:
                self.answer_json({"error": str(error)}, HTTPStatus.UNPROCESSABLE_ENTITY)

        def do_GET(self):  # noqa: N802 (http.server's name)
            self.serve("GET")

        def do_POST(self):  # noqa: N802
            self.serve("POST")

        def get(self, path: str, query: dict) -> None:
            if path in ("", "index.html"):
                path = "index.html"
            if path in STATIC:
                return self.answer(HTTPStatus.OK, (WEB / path).read_bytes(), STATIC[path])
            if path == "api/items":
                names = [editor.workspace.name(p) for p in editor.workspace.neutrals()]
                return self.answer_json(
                    {"items": names, "reruns": editor.workspace.inputs_tree() is not None}
                )
            if path == "api/face":
                return self.answer_json(editor.face(query.get("item", "")).description())
            if path == "api/geometry":
                face = editor.face(query.get("item", ""))
                return self.answer(
                    HTTPStatus.OK, face.geometry(query.get("what", "")), "application/octet-stream"
                )
            if path == "api/photo":
                return self.answer(HTTPStatus.OK, photo_png(editor.face(query.get("item", ""))), "image/png")
            if path == "api/automatic":
                return self.answer_json(editor.face(query.get("item", "")).automatic.to_json())
            if path == "api/dry-run":
                return self.answer_json(editor.dry_run())
            if path == "api/picture":
                return self.answer(HTTPStatus.OK, editor.picture(query.get("name", "")), "image/png")
            raise RequestError(f"no such page: {path}", HTTPStatus.NOT_FOUND)

        def post(self, path: str, data: dict) -> None:
            face = editor.face(data.get("item", ""))
            if path == "api/cast":
                origin, direction = vector(data.get("origin")), vector(data.get("direction"))
                return self.answer_json({"point": face.cast(origin, direction)})
            if path == "api/closest":
                return self.answer_json({"point": face.closest(vector(data.get("point")))})
            if path == "api/save":
                return self.answer_json(face.save(data.get("landmarks")))
            if path == "api/rerun":
                return self.answer_json(editor.rerun(data["item"]))
            raise RequestError(f"no such action: {path}", HTTPStatus.NOT_FOUND)

    return Handler


def vector(value) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64) if isinstance(value, list) else None
    if array is None or array.shape != (3,) or not np.all(np.isfinite(array)):
        raise RequestError("a point or direction is three finite numbers")
    return array


def serve(editor: Editor, port: int = 0) -> ThreadingHTTPServer:
    """The server on 127.0.0.1 (a free port with 0); call ``serve_forever`` on it."""
    return ThreadingHTTPServer(("127.0.0.1", port), handler_for(editor))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.landmark_editor", description=__doc__.split("\n")[0]
    )
    parser.add_argument("folder", type=Path, help="a capture or target folder, or an inputs tree")
    parser.add_argument("--port", type=int, default=0, help="default: a free one")
    parser.add_argument("--workdir", type=Path, help="where your runs are (snakemake -d); default: here")
    parser.add_argument(
        "--config", nargs="*", default=[], help="KEY=VALUE passed to the reruns (results_dir=...)"
    )
    args = parser.parse_args(argv)
    try:
        editor = Editor(args.folder, args.workdir, args.config)
    except RequestError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    server = serve(editor, args.port)
    reader = None
    try:  # from here on, so that a Ctrl-C at once (even while the URL prints) stops cleanly too
        host, port = server.server_address[:2]
        url = f"http://{host}:{port}/{editor.token}/"
        # the URL first: what the readers may print (a library's warning) comes after it
        print(f"landmark editor for {editor.workspace.root}: {url}", flush=True)
        reader = editor.preload()
        server.serve_forever()
    except KeyboardInterrupt:
        print("stopped", flush=True)
    finally:
        server.server_close()
        editor.stopping.set()
        editor.runs.stop()
        if reader is not None:
            reader.join()
    return 0


if __name__ == "__main__":
    sys.exit(main())
