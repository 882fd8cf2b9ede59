# USD: each pair's frames as one time-sampled mesh (stages/usd_export.py).


rule usd_export:
    input:
        template=usd_template,
        points=pair_points,
    output:
        pair_file("animation.usdc"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/usd_export.log"),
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
