"""An edited frame is pictured and scored again, and no other frame is (stages/core/output_cache.py)."""

from __future__ import annotations

import json

import numpy as np

from stages.core.output_cache import OutputCache


def test_a_key_changes_with_what_the_output_is_made_of_and_with_the_code(tmp_path):
    code = tmp_path / "stage.py"
    code.write_text("A = 1\n")
    cache = OutputCache(tmp_path / "cache", [str(code)])
    frame = np.arange(12.0).reshape(4, 3)
    key = cache.key("views", frame, None)
    assert key == OutputCache(tmp_path / "cache", [str(code)]).key("views", frame, None)
    assert key != cache.key("views", frame + 1e-9, None)
    assert key != cache.key("views", frame.astype(np.float32), None)  # same values, other bytes
    assert key != cache.key("views", frame.reshape(3, 4), None)
    assert cache.key("ab", "c") != cache.key("a", "bc")
    code.write_text("A = 2\n")  # the code that makes the output changed
    assert key != OutputCache(tmp_path / "cache", [str(code)]).key("views", frame, None)

    out = tmp_path / "out" / "sheet.png"
    assert not cache.take(key, out) and not out.exists()
    out.parent.mkdir()
    out.write_bytes(b"picture")
    cache.keep(key, out)
    out.unlink()
    assert cache.take(key, out) and out.read_bytes() == b"picture"
    cache.keep_row(key, {"spikes": 3, "E median": 0.25, "blink": False})
    assert cache.take_row(key) == {"spikes": 3, "E median": 0.25, "blink": False}
    cache.keep_array(key, np.eye(3, dtype=np.uint8))
    assert (cache.take_array(key) == np.eye(3)).all()
    for stored in (tmp_path / "cache").rglob(f"{key}.*"):  # a damaged entry is made again, not an error
        stored.write_bytes(b"\x00")
    assert cache.take_row(key) is None and cache.take_array(key) is None
    keeps_nothing = OutputCache(None, [str(code)])
    keeps_nothing.keep(key, out)
    assert not keeps_nothing.take(key, tmp_path / "elsewhere.png") and keeps_nothing.take_row(key) is None


def test_an_edited_frame_is_pictured_and_scored_again_and_no_other(finished_run, tmp_path, monkeypatch):
    """A transfer job's frames share one folder, so Snakemake reruns every picture and score that reads
    it when one of its frames changes. Given the workflow's cache (results/.cache), the stages draw and
    score the changed frame alone and give the others' files byte for byte as drawing them gives."""
    from stages.core.frames import read_points
    from stages.core.landmarks import read_landmarks
    from stages.core.mesh_io import read_mesh
    from stages.evaluation import metrics, pictures

    assert any((finished_run / "results" / ".cache").rglob("*.png"))  # the workflow keeps its cache there
    pair = finished_run / "results" / "actor" / "broad"
    target = read_mesh(finished_run / "in" / "targets" / "broad" / "neutral.obj")
    marks = read_landmarks(finished_run / "results" / "targets" / "broad" / "landmarks.json").points
    names, points = read_points(sorted((pair / "points").glob("*.npz")))
    kept, edited = names[1], names[2]
    frames = {kept: points[1], edited: points[2]}
    drawn = []
    render = pictures.render
    monkeypatch.setattr(pictures, "render", lambda *a, **k: drawn.append(1) or render(*a, **k))
    cache = pictures.picture_cache(tmp_path / "cache")
    pictures.views(target, marks, frames, None, tmp_path / "before", cache)
    assert len(drawn) == 4  # two views of each frame
    frames[edited] = frames[edited] + [0.0, 0.01, 0.0]
    pictures.views(target, marks, frames, None, tmp_path / "after", cache)
    assert len(drawn) == 6  # the edited frame's two views alone
    pictures.views(target, marks, frames, None, tmp_path / "uncached")
    for view in ("front", "three_quarter"):
        picture = f"{kept}_{view}.png"
        assert (tmp_path / "after" / picture).read_bytes() == (tmp_path / "uncached" / picture).read_bytes()
        picture = f"{edited}_{view}.png"
        assert (tmp_path / "after" / picture).read_bytes() == (tmp_path / "uncached" / picture).read_bytes()
        assert (tmp_path / "after" / picture).read_bytes() != (tmp_path / "before" / picture).read_bytes()

    source = read_mesh(finished_run / "in" / "captures" / "actor" / "neutral.obj")
    source_marks = read_landmarks(finished_run / "results" / "actor" / "landmarks.json").points
    source_frames = [source.vertices, source.vertices * 1.01]
    checked = []
    check = metrics.SurfaceCheck.__call__
    monkeypatch.setattr(metrics.SurfaceCheck, "__call__", lambda *a: checked.append(1) or check(*a))
    scores = metrics.score_cache(tmp_path / "cache")
    results = [points[1], points[2]]
    first = metrics.mesh_metrics(source, source_frames, source_marks, target, marks, results, None, scores)
    assert len(checked) == 4  # the source's and the result's surface, per frame
    results[1] = results[1] + [0.0, 0.01, 0.0]
    again = metrics.mesh_metrics(source, source_frames, source_marks, target, marks, results, None, scores)
    assert len(checked) == 5  # the edited result's surface alone: its source frame's is kept
    fresh = metrics.mesh_metrics(source, source_frames, source_marks, target, marks, results)
    assert json.dumps(again) == json.dumps(fresh) and again[0] == first[0]
    # a target added later: the source frames' surfaces are the same for it, and are not checked again
    other, marked = target.with_vertices(target.vertices * 1.1), marks * 1.1
    theirs = [r * 1.1 for r in results]
    added = metrics.mesh_metrics(source, source_frames, source_marks, other, marked, theirs, None, scores)
    assert len(checked) == 5 + 4 + 2  # the uncached scoring's four, then the added target's two results
    alone = metrics.mesh_metrics(source, source_frames, source_marks, other, marked, theirs)
    assert json.dumps(added) == json.dumps(alone)


def test_a_sheet_of_unchanged_meshes_is_taken_whole_and_one_of_an_edited_mesh_drawn_again(
    finished_run, tmp_path, monkeypatch
):
    """A pictured frame's sheet reruns whenever its transfer job's folder changes. With the cache it is
    not put together and encoded again where none of its meshes changed: the same bytes as drawing it."""
    from stages.core.mesh_io import read_mesh, write_mesh
    from stages.evaluation import pictures

    source = finished_run / "in" / "captures" / "actor" / "neutral.obj"
    target = finished_run / "in" / "targets" / "broad" / "neutral.obj"
    marks = [finished_run / "results" / "actor" / "landmarks.json"] * 2
    marks += [finished_run / "results" / "targets" / "broad" / "landmarks.json"] * 2
    result = tmp_path / "result.obj"
    mesh = read_mesh(target)
    write_mesh(mesh, result)

    def sheet(out, cache=True):
        meshes = [str(path) for path in (source, source, target, result)]
        argv = ["sheet", "--labels", "source neutral", "source", "target", "vtc", "--meshes", *meshes]
        argv += ["--landmarks", *map(str, marks), "--out", str(out)]
        assert pictures.main(argv + (["--cache-dir", str(tmp_path / "cache")] if cache else [])) == 0

    put_together, reads = [], []
    side_by_side, read_mesh_of = pictures.side_by_side, pictures.read_mesh
    monkeypatch.setattr(pictures, "side_by_side", lambda *a: put_together.append(1) or side_by_side(*a))
    monkeypatch.setattr(pictures, "read_mesh", lambda path: reads.append(path) or read_mesh_of(path))
    sheet(tmp_path / "first.png")
    assert len(reads) == 4
    sheet(tmp_path / "again.png")
    assert len(put_together) == 1 and len(reads) == 4  # the same files: not even read as meshes
    assert (tmp_path / "again.png").read_bytes() == (tmp_path / "first.png").read_bytes()
    result.write_text(result.read_text() + "# the same mesh, other bytes\n")
    sheet(tmp_path / "same.png")
    assert len(put_together) == 1 and len(reads) == 8  # read, and taken by what the meshes hold
    assert (tmp_path / "same.png").read_bytes() == (tmp_path / "first.png").read_bytes()
    write_mesh(mesh.with_vertices(mesh.vertices + [0.0, 0.01, 0.0]), result)  # the result edited
    sheet(tmp_path / "edited.png")
    sheet(tmp_path / "uncached.png", cache=False)
    assert len(put_together) == 3
    assert (tmp_path / "edited.png").read_bytes() == (tmp_path / "uncached.png").read_bytes()
    assert (tmp_path / "edited.png").read_bytes() != (tmp_path / "first.png").read_bytes()


def test_a_sheet_made_after_its_frames_views_takes_the_results_view_from_them(
    finished_run, tmp_path, monkeypatch
):
    """The front view of a pictured result is the picture of it that its sheet shows: made by the views
    first (the pictures job), the sheet takes it rather than render it again, and comes out the same."""
    from stages.core.frames import read_points
    from stages.core.landmarks import read_landmarks
    from stages.core.mesh_io import read_mesh
    from stages.evaluation import pictures

    pair = finished_run / "results" / "actor" / "broad"
    target = finished_run / "in" / "targets" / "broad" / "neutral.obj"
    marks = finished_run / "results" / "targets" / "broad" / "landmarks.json"
    source_marks = finished_run / "results" / "actor" / "landmarks.json"
    names, points = read_points(sorted((pair / "points").glob("chunk_*.npz")))
    name = names[1]
    result = next((pair / "chunks").glob(f"*/{name}.obj"))
    cache = pictures.picture_cache(tmp_path / "cache")
    template = read_mesh(target)
    pictures.views(template, read_landmarks(marks).points, {name: points[1]}, None, tmp_path / "views", cache)
    drawn = []
    render = pictures.render
    monkeypatch.setattr(pictures, "render", lambda *a, **k: drawn.append(1) or render(*a, **k))

    def sheet(out, cached=True):
        meshes = [
            finished_run / "in" / "captures" / "actor" / p for p in ("neutral.obj", f"frames/{name}.obj")
        ]
        argv = ["sheet", "--labels", "source neutral", "source", "target", "vtc", "--meshes"]
        argv += [str(path) for path in (*meshes, target, result)]
        argv += ["--landmarks", *map(str, [source_marks, source_marks, marks, marks]), "--out", str(out)]
        assert pictures.main(argv + (["--cache-dir", str(tmp_path / "cache")] if cached else [])) == 0

    sheet(tmp_path / "sheet.png")
    assert len(drawn) == 3  # the source's neutral and frame, the target: the result's view was kept
    sheet(tmp_path / "drawn.png", cached=False)
    assert len(drawn) == 3 + 4
    assert (tmp_path / "sheet.png").read_bytes() == (tmp_path / "drawn.png").read_bytes()
