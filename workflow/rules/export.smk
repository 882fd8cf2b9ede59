# USD: each pair's frames as one time-sampled mesh per method (stages/usd_export.py).


rule usd_export:
    input:
        template=usd_template,
        points=chunk_points,
    output:
        method_file("animation.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/usd_export.log"),
    params:
        fps=config["fps"],
        meters_per_unit=config["meters_per_unit"],
        up_axis=config["up_axis"],
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.usd_export --template {input.template:q} --points {input.points:q} --out {output:q}"
        " --fps {params.fps} --meters-per-unit {params.meters_per_unit} --up-axis {params.up_axis}"
        " --name {wildcards.target:q} 2> {log:q}"


rule usd_over:
    """For a USD asset: a layer of overs that animates the asset's own prims, to put over it."""
    input:
        template=target_neutral,
        points=chunk_points,
    output:
        method_file("animation_over.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/usd_over.log"),
    params:
        fps=config["fps"],
    shell:
        "python -m stages.usd_export --over --template {input.template:q} --points {input.points:q}"
        " --out {output:q} --fps {params.fps} 2> {log:q}"
