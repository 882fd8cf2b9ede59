# A capture's shape set as a rig: the shapes are transferred like frames (the `transfer` rule's
# `shapes` job), the capture's weights are solved once per capture in the source's own space
# (stages/shape_weights.py), and each pair and method gets rig.usdc (stages/rig_export.py).


rule shape_weights:
    """Each frame as the neutral plus weighted shapes, weights in [0, 1]: once per capture."""
    input:
        checked=lambda w: [at(rules.check_frames.output[0], capture=w.capture, chunk=c) for c in capture_chunks(w.capture)],
        neutral=lambda w: CAPTURES[w.capture][0],
        shapes=lambda w: SHAPES[w.capture],
        frames=lambda w: frame_files(w.capture, CAPTURES[w.capture][1]),
    output:
        capture_file("weights.json"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/shape_weights.log"),
    resources:
        mem_mb=4000,
        runtime=10,
    shell:
        "python -m stages.shape_weights --neutral {input.neutral:q} --shapes {input.shapes:q}"
        " --frames {input.frames:q} --out {output:q} 2> {log:q}"


rule rig:
    input:
        template=usd_template,
        shapes=shape_points,
        weights=capture_weights,
    output:
        method_file("rig.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/rig.log"),
    params:
        arguments=rig_arguments,
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.rig_export --template {input.template:q} --shapes {input.shapes:q}"
        " --out {output:q} {params.arguments} 2> {log:q}"


use rule rig as rig_usda with:
    output:
        method_file("rig.usda"),
    log:
        method_file("logs/rig_usda.log"),


rule rig_residual:
    """The rig with what the weights miss of the transferred frames: it sublayers rig.usdc."""
    input:
        template=usd_template,
        shapes=shape_points,
        weights=capture_weights,
        frames=chunk_points,
        rig=rules.rig.output[0],
    output:
        method_file("rig_residual.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/rig_residual.log"),
    params:
        arguments=rig_arguments,
    resources:
        mem_mb=4000,
        runtime=10,
    shell:
        "python -m stages.rig_export --template {input.template:q} --shapes {input.shapes:q}"
        " --rig {input.rig:q} {params.arguments} --frames {input.frames:q}"
        " --residual-out {output:q} 2> {log:q}"
