# Quality of every result (paper Sect. VII, issue "show the quality"): per pair and method
# the figures of stages/metrics.py, pictures (stages/pictures.py), a side-by-side sheet per
# pictured frame, and one table over everything (stages/evaluation.py). Every output here
# also goes into `snakemake --report`.

REPORT = "../report"


for _capture, _target in (pair for pair in PAIRS if evaluated(pair[1])):
    _pair = pair_dir(_capture, _target)
    _photos = is_photo(TARGETS[_target])
    for _method in pair_methods(_capture, _target):
        _out = _pair / method_dir(_method)
        _label = json.dumps({"capture": _capture, "target": _target, "method": _method})
        _refs = references(_capture, _target)

        if _photos:

            rule:
                name:
                    f"metrics_{rule_id(_capture)}_{rule_id(_target)}_{_method}"
                input:
                    target=TARGETS[_target],
                    target_landmarks=used_target_landmarks_2d(_capture, _target, _method),
                    results=photo_results(_capture, _target, _method),
                    references=_refs,
                    reference_landmarks=landmark_files([r.with_suffix(".landmarks.json") for r in _refs]),
                output:
                    json=_out / "metrics.json",
                    csv=report(_out / "metrics.csv", caption=f"{REPORT}/metrics_2d.rst", category="Figures per frame",
                               subcategory=f"{_capture} onto {_target}", labels=labels(_capture, _target, _method)),
                log:
                    _out / "logs" / "metrics.log",
                conda:
                    CONDA_ENV
                params:
                    label=_label,
                shell:
                    "python -m stages.metrics --photos --target-neutral {input.target:q}"
                    " --target-landmarks {input.target_landmarks:q} --results {input.results:q}"
                    " --references {input.references:q} --label {params.label:q}"
                    " --out-json {output.json:q} --out-csv {output.csv:q} 2> {log:q}"

            continue

        # 3D: scored chunk by chunk (an edited frame rescores only its chunk), then joined
        _scored = [_out / "metrics" / f"{chunk_name(k)}.json" for k in range(len(chunks(_capture)))]
        for _k, _scored_chunk in enumerate(_scored):

            rule:
                name:
                    f"metrics_{rule_id(_capture)}_{rule_id(_target)}_{_method}_{_k:03d}"
                input:
                    **metrics_inputs_3d(_capture, _target, _method, _k),
                output:
                    _scored_chunk,
                log:
                    _out / "logs" / f"metrics_{chunk_name(_k)}.log",
                conda:
                    CONDA_ENV
                resources:
                    mem_mb=2000,
                    runtime=20,
                shell:
                    "python -m stages.metrics --source-neutral {input.source:q} --source-frames {input.frames:q}"
                    " --source-landmarks {input.source_landmarks:q} --target-neutral {input.target:q}"
                    " --target-landmarks {input.target_landmarks:q} --points {input.points:q}"
                    " --references {input.references:q} --out-json {output:q} 2> {log:q}"

        rule:
            name:
                f"metrics_{rule_id(_capture)}_{rule_id(_target)}_{_method}"
            input:
                _scored,
            output:
                json=_out / "metrics.json",
                csv=report(_out / "metrics.csv", caption=f"{REPORT}/metrics_3d.rst", category="Figures per frame",
                           subcategory=f"{_capture} onto {_target}", labels=labels(_capture, _target, _method)),
            log:
                _out / "logs" / "metrics.log",
            conda:
                CONDA_ENV
            params:
                label=_label,
            resources:
                mem_mb=1000,
                runtime=5,
            shell:
                "python -m stages.metrics --merge {input:q} --label {params.label:q}"
                " --out-json {output.json:q} --out-csv {output.csv:q} 2> {log:q}"

        _frames = picture_frames(_capture)
        _views = [_out / "pictures" / f"{f}_{v}.png" for f in _frames for v in ("front", "three_quarter")]
        _maps = [_out / "pictures" / f"{f}_error.png" for f in _frames] if _refs else []
        _by_stem = {p.stem: p for p in _refs}

        rule:
            name:
                f"pictures_{rule_id(_capture)}_{rule_id(_target)}_{_method}"
            input:
                template=TARGETS[_target],
                landmarks=_pair / "landmarks" / "target.json",
                # only the chunks that hold the pictured frames: editing another frame leaves these be
                points=[chunk_files(_capture, _target, _method, "points", ".npz")[k]
                        for k in chunks_holding(_capture, _frames)],
                references=[_by_stem[f] for f in _frames] if _refs else [],
            output:
                views=[report(p, caption=f"{REPORT}/views.rst", category="Result views",
                              subcategory=f"{_capture} onto {_target}", labels=labels(_capture, _target, _method)
                              | {"picture": p.stem}) for p in _views],
                maps=[report(p, caption=f"{REPORT}/heat_map.rst", category="Error heat maps",
                             subcategory=f"{_capture} onto {_target}", labels=labels(_capture, _target, _method)
                             | {"frame": p.stem}) for p in _maps],
            log:
                _out / "logs" / "pictures.log",
            conda:
                CONDA_ENV
            params:
                frames=_frames,
                out_dir=_out / "pictures",
            resources:
                mem_mb=2000,
                runtime=20,
            shell:
                "python -m stages.pictures views --template {input.template:q} --landmarks {input.landmarks:q}"
                " --points {input.points:q} --frames {params.frames:q} --references {input.references:q}"
                " --out-dir {params.out_dir:q} > {log:q} 2>&1"

        if config.get("preview", False):

            rule:
                name:
                    f"preview_{rule_id(_capture)}_{rule_id(_target)}_{_method}"
                input:
                    template=TARGETS[_target],
                    landmarks=_pair / "landmarks" / "target.json",
                    points=chunk_files(_capture, _target, _method, "points", ".npz"),
                output:
                    report(_out / "preview.mp4", caption=f"{REPORT}/preview.rst", category="Previews",
                           subcategory=f"{_capture} onto {_target}", labels=labels(_capture, _target, _method)),
                log:
                    _out / "logs" / "preview.log",
                conda:
                    CONDA_ENV
                params:
                    fps=config.get("fps", 30),
                resources:
                    mem_mb=2000,
                    runtime=60,
                shell:
                    "python -m stages.pictures preview --template {input.template:q} --landmarks {input.landmarks:q}"
                    " --points {input.points:q} --fps {params.fps} --out {output:q} > {log:q} 2>&1"

    # One sheet per pictured frame: source neutral, source expression, target, each method.
    _methods = pair_methods(_capture, _target)
    _suffix = ".png" if _photos else result_suffix(_target)
    for _frame in picture_frames(_capture):
        _source_frame = next(f for f in CAPTURES[_capture][1] if f.stem == _frame)
        _results = [_pair / method_dir(m) / "frames" / f"{_frame}{_suffix}" for m in _methods]
        _items = [CAPTURES[_capture][0], _source_frame, TARGETS[_target], *_results]
        _names = ["source neutral", f"source {_frame}", "target", *_methods]
        _marks = [_pair / "landmarks" / n for n in ("source.json", "source.json", "target.json")]
        _marks += [_pair / "landmarks" / "target.json"] * len(_methods)

        rule:
            name:
                f"sheet_{rule_id(_capture)}_{rule_id(_target)}_{rule_id(_frame)}"
            input:
                pictured=_items,
                landmarks=[] if _photos else _marks,
            output:
                report(_pair / "sheets" / f"{_frame}.png", caption=f"{REPORT}/sheet.rst", category="Side by side",
                       subcategory=f"{_capture} onto {_target}", labels={"pair": f"{_capture} onto {_target}",
                                                                         "frame": _frame}),
            log:
                _pair / "logs" / f"sheet_{_frame}.log",
            conda:
                CONDA_ENV
            params:
                kind="--photos" if _photos else "--meshes",
                names=_names,
                landmarks="" if _photos else "--landmarks",
            resources:
                mem_mb=2000,
                runtime=10,
            shell:
                "python -m stages.pictures sheet --labels {params.names:q} {params.kind} {input.pictured:q}"
                " {params.landmarks} {input.landmarks:q} --out {output:q} > {log:q} 2>&1"


rule evaluation:
    input:
        metrics=[pair_dir(c, t) / method_dir(m) / "metrics.json" for c, t in PAIRS if evaluated(t)
                 for m in pair_methods(c, t)],
        timing=[p for c, t in PAIRS if evaluated(t) and not is_photo(TARGETS[t]) for m in pair_methods(c, t)
                for p in chunk_files(c, t, m, "timing", ".json")],
    output:
        csv=RESULTS / "evaluation.csv",
        markdown=RESULTS / "evaluation.md",
        html=report(RESULTS / "evaluation.html", caption=f"{REPORT}/evaluation.rst", category="Summary"),
    log:
        RESULTS / "logs" / "evaluation.log",
    conda:
        CONDA_ENV
    shell:
        "python -m stages.evaluation --metrics {input.metrics:q} --timing {input.timing:q}"
        " --out-csv {output.csv:q} --out-markdown {output.markdown:q} --out-html {output.html:q} 2> {log:q}"
