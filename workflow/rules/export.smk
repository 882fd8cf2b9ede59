# USD: each pair's frames as one time-sampled mesh per method (stages/usd_export.py).

for _method in METHODS_FOR_MESHES:

    rule:
        name:
            "usd_export" if _method == "vtc" else f"usd_export_{_method}"
        input:
            template=usd_template,
            points=lambda w, m=_method: chunk_files(w.capture, w.target, m, "points", ".npz"),
        output:
            pair_file(f"{method_dir(_method)}animation.usdc"),
        conda:
            CONDA_ENV
        log:
            pair_file(f"{method_dir(_method)}logs/usd_export.log"),
        params:
            fps=config.get("fps", 30),
            meters_per_unit=config.get("meters_per_unit", 0.01),
            up_axis=config.get("up_axis", "Y"),
        resources:
            mem_mb=2000,
            runtime=10,
        shell:
            "python -m stages.usd_export --template {input.template:q} --points {input.points:q} --out {output:q}"
            " --fps {params.fps} --meters-per-unit {params.meters_per_unit} --up-axis {params.up_axis}"
            " --name {wildcards.target:q} 2> {log:q}"
