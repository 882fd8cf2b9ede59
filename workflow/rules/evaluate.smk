# Quality of every result (paper Sect. VII): per pair and method the figures of
# stages/evaluation/metrics.py, pictures (stages/evaluation/pictures.py), a side-by-side sheet per
# pictured frame, and one table over everything (stages/evaluation/table.py). Every output here
# also goes into `snakemake --report`.


rule metrics:
    input:
        unpack(metrics_inputs),
    output:
        json=method_file("metrics.json"),
        csv=report(method_file("metrics.csv"), caption=f"{REPORT}/metrics.rst", category="Figures per frame",
                   subcategory="{capture} onto {target}", labels=labels),
    log:
        method_file("logs/metrics.log"),
    conda:
        CONDA_ENV
    params:
        arguments=metrics_arguments,
        label=lambda w: json.dumps({"capture": w.capture, "target": w.target, "method": METHOD_OF_DIR[w.method_dir]}),
    resources:
        mem_mb=1000,
        runtime=5,
    shell:
        "python -m stages.evaluation.metrics {params.arguments} --label {params.label:q}"
        " --out-json {output.json:q} --out-csv {output.csv:q} 2> {log:q}"


rule shape_set_metrics:
    """A shape set's scores, one row per shape (the table's `shapes` rows)."""
    input:
        scored=lambda w: chunk_scores(dict(w.items()), SHAPES_CHUNK),
    output:
        method_file("shape_metrics.json"),
    log:
        method_file("logs/shape_metrics.log"),
    conda:
        CONDA_ENV
    params:
        label=lambda w: json.dumps({"capture": w.capture, "target": w.target, "method": METHOD_OF_DIR[w.method_dir],
                                    "rows": "shapes"}),
    shell:
        "python -m stages.evaluation.metrics --merge {input.scored:q} --label {params.label:q}"
        " --out-json {output:q} 2> {log:q}"


rule pictures:
    """Front and three-quarter views of the pictured frames, and heat maps where references are given."""
    input:
        template=target_neutral,
        landmarks=rules.target_landmarks.output.landmarks,
        points=pictured_points,
        references=pictured_references,
    output:
        report(directory(method_file("pictures")), patterns=["{picture}.png"], caption=f"{REPORT}/views.rst",
               category="Result views", subcategory="{capture} onto {target}", labels=labels),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    log:
        method_file("logs/pictures.log"),
    conda:
        CONDA_ENV
    params:
        frames=lambda w: picture_frames(w.capture),
        cache=OUTPUT_CACHE,
    # the longest job a transfer leaves (it starts a renderer): started first, it ends beside the short
    # ones instead of after them
    priority: 1
    resources:
        mem_mb=2000,
        runtime=20,
    shell:
        "python -m stages.evaluation.pictures views --template {input.template:q} --landmarks {input.landmarks:q}"
        " --points {input.points:q} --frames {params.frames:q} --references {input.references:q}"
        " --out-dir {output:q} --cache-dir {params.cache:q} > {log:q} 2>&1"


rule preview:
    input:
        template=target_neutral,
        landmarks=rules.target_landmarks.output.landmarks,
        points=chunk_points,
    output:
        report(method_file("preview.mp4"), caption=f"{REPORT}/preview.rst", category="Previews",
               subcategory="{capture} onto {target}", labels=labels),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    log:
        method_file("logs/preview.log"),
    conda:
        CONDA_ENV
    params:
        fps=config["fps"],
    resources:
        mem_mb=2000,
        runtime=60,
    shell:
        "python -m stages.evaluation.pictures preview --template {input.template:q} --landmarks {input.landmarks:q}"
        " --points {input.points:q} --fps {params.fps} --out {output:q} > {log:q} 2>&1"


rule sheet:
    """One picture per pictured frame: source neutral, source expression, target, each method."""
    input:
        unpack(sheet_inputs),
    output:
        report(pair_file("sheets/{frame}.png"), caption=f"{REPORT}/sheet.rst", category="Side by side",
               subcategory="{capture} onto {target}", labels={"pair": "{capture} onto {target}", "frame": "{frame}"}),
    log:
        pair_file("logs/sheet_{frame}.log"),
    conda:
        CONDA_ENV
    params:
        names=lambda w: ["source neutral", f"source {w.frame}", "target", *pair_methods(w.capture, w.target)],
        results=sheet_results,
        kind=lambda w: "--photos" if is_photo(TARGETS[w.target]) else "--meshes",
        landmarks=lambda w: "" if is_photo(TARGETS[w.target]) else "--landmarks",
        cache=OUTPUT_CACHE,
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.evaluation.pictures sheet --labels {params.names:q} {params.kind} {input.pictured:q} {params.results:q}"
        " {params.landmarks} {input.landmarks:q} --out {output:q} --cache-dir {params.cache:q} > {log:q} 2>&1"


rule evaluation:
    input:
        metrics=evaluated_metrics(),
        timing=evaluated_timing(),
    output:
        csv=RESULTS / "evaluation.csv",
        markdown=RESULTS / "evaluation.md",
        html=report(RESULTS / "evaluation.html", caption=f"{REPORT}/evaluation.rst", category="Summary"),
    log:
        RESULTS / "logs" / "evaluation.log",
    conda:
        CONDA_ENV
    shell:
        "python -m stages.evaluation.table --metrics {input.metrics:q} --timing {input.timing:q}"
        " --out-csv {output.csv:q} --out-markdown {output.markdown:q} --out-html {output.html:q} 2> {log:q}"
