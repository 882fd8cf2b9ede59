# A capture's shape set as a rig: the shapes are transferred like frames (the `transfer` rule's
# `shapes` job), the capture's weights are solved once per capture in the source's own space
# (stages/shape_weights.py), and each pair and method gets rig.usdc (stages/rig_export.py).


rule shape_weights:
    """Each frame as the neutral plus weighted shapes, weights in [0, 1]: once per capture."""
    input:
        checked=capture_checks,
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
    """A capture with frames: the rig, then the rig with what the weights miss of the transferred
    frames (it sublayers rig.usdc), in one process (stages/one_process.py): the two always rerun
    together, and as two jobs each paid Python's, numpy's and USD's start."""
    input:
        template=usd_template,
        shapes=shape_points,
        weights=capture_weights,
        frames=chunk_points,
    output:
        rig=method_file("rig.usdc"),
        residual=method_file("rig_residual.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
        capture=CAPTURES_WITH_FRAMES,
    conda:
        CONDA_ENV
    log:
        method_file("logs/rig.log"),
    params:
        arguments=rig_arguments,
    resources:
        mem_mb=4000,
        runtime=20,
    shell:
        "python -m stages.one_process stages.rig_export --template {input.template:q}"
        " --shapes {input.shapes:q} --out {output.rig:q} {params.arguments}"
        " --then stages.rig_export --template {input.template:q} --shapes {input.shapes:q}"
        " --rig {output.rig:q} {params.arguments} --frames {input.frames:q}"
        " --residual-out {output.residual:q} 2> {log:q}"


rule shape_set_rig:
    """A shape set alone (a capture without frames): its rig."""
    input:
        template=usd_template,
        shapes=shape_points,
        weights=capture_weights,
    output:
        rig=method_file("rig.usdc"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
        capture=SHAPE_SETS_ALONE,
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
        " --out {output.rig:q} {params.arguments} 2> {log:q}"


use rule shape_set_rig as rig_usda with:
    output:
        rig=method_file("rig.usda"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    log:
        method_file("logs/rig_usda.log"),
