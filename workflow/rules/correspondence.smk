# Per (capture, target): input checks -> landmarks (landmarks.json, else detected) -> alignment -> cylindrical projection ->
# mesh image -> resampling -> topology correction (paper Sect. V-A).

rule check_target:
    input:
        neutral=target_neutral,
    output:
        pair_file("checked_target.json"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/check_target.log"),
    shell:
        "python -m stages.check_inputs --neutral {input.neutral:q} --out {output:q} 2> {log:q}"


rule source_landmarks:
    input:
        # Every frame is checked before any heavy work; ancient: a frame edit re-checks its
        # chunk without rerunning the correspondence, which depends on the neutral only.
        checked=lambda w: [ancient(p) for p in capture_checks(w.capture)],
        mesh=source_neutral,
        landmarks=lambda w: given_landmarks(CAPTURES[w.capture][0]),
    output:
        landmarks=pair_file("landmarks/source.json"),
        picture=pair_file("landmarks/source.png"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/source_landmarks.log"),
    params:
        landmarks=lambda w: landmarks_beside(CAPTURES[w.capture][0]),
    shell:
        "python -m stages.landmarks3d --mesh {input.mesh:q} --landmarks {params.landmarks:q}"
        " --out {output.landmarks:q} --picture {output.picture:q} > {log:q} 2>&1"


rule target_landmarks:
    input:
        checked=pair_file("checked_target.json"),
        mesh=target_neutral,
        landmarks=lambda w: given_landmarks(TARGETS[w.target]),
    output:
        landmarks=pair_file("landmarks/target.json"),
        picture=pair_file("landmarks/target.png"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/target_landmarks.log"),
    params:
        landmarks=lambda w: landmarks_beside(TARGETS[w.target]),
    shell:
        "python -m stages.landmarks3d --mesh {input.mesh:q} --landmarks {params.landmarks:q}"
        " --out {output.landmarks:q} --picture {output.picture:q} > {log:q} 2>&1"


rule align:
    input:
        source_landmarks=pair_file("landmarks/source.json"),
        target=target_neutral,
        target_landmarks=pair_file("landmarks/target.json"),
    output:
        transform=pair_file("alignment.json"),
        mesh=pair_file("target_aligned.obj"),
        landmarks=pair_file("landmarks/target_aligned.json"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/align.log"),
    shell:
        "python -m stages.align --source-landmarks {input.source_landmarks:q} --target-mesh {input.target:q}"
        " --target-landmarks {input.target_landmarks:q} --out-transform {output.transform:q}"
        " --out-mesh {output.mesh:q} --out-landmarks {output.landmarks:q} 2> {log:q}"


rule cylindrical_source:
    input:
        mesh=source_neutral,
        landmarks=pair_file("landmarks/source.json"),
    output:
        mesh=pair_file("cylindrical/source.obj"),
        frame=pair_file("cylindrical/frame.json"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/cylindrical_source.log"),
    shell:
        "python -m stages.cylindrical --mesh {input.mesh:q} --frame-landmarks {input.landmarks:q}"
        " --out-mesh {output.mesh:q} --out-frame {output.frame:q} 2> {log:q}"


rule cylindrical_target:
    input:
        mesh=pair_file("target_aligned.obj"),
        landmarks=pair_file("landmarks/source.json"),
    output:
        pair_file("cylindrical/target.obj"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/cylindrical_target.log"),
    shell:
        "python -m stages.cylindrical --mesh {input.mesh:q} --frame-landmarks {input.landmarks:q}"
        " --out-mesh {output:q} 2> {log:q}"


rule mesh_image:
    input:
        mesh=pair_file("cylindrical/target.obj"),
        frame=pair_file("cylindrical/frame.json"),
    output:
        image=pair_file("mesh_image.exr"),
        extent=pair_file("mesh_image.exr.json"),
        coverage=pair_file("mesh_image_coverage.png"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/mesh_image.log"),
    params:
        width=config.get("mesh_image_width", 2048),
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.mesh_image --cylindrical-mesh {input.mesh:q} --frame {input.frame:q}"
        " --width {params.width} --out {output.image:q} --coverage {output.coverage:q} > {log:q} 2>&1"


rule resample:
    input:
        source=source_neutral,
        source_landmarks=pair_file("landmarks/source.json"),
        target=pair_file("target_aligned.obj"),
        target_landmarks=pair_file("landmarks/target_aligned.json"),
        frame=pair_file("cylindrical/frame.json"),
        image=pair_file("mesh_image.exr"),
        cylindrical=pair_file("cylindrical/target.obj"),
    output:
        correspondence=pair_file("correspondence.npz"),
        report=pair_file("correspondence.json"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/resample.log"),
    params:
        sampler=config.get("sampler", "mesh_image"),
    shell:
        "python -m stages.resample --source-mesh {input.source:q} --source-landmarks {input.source_landmarks:q}"
        " --target-mesh {input.target:q} --target-landmarks {input.target_landmarks:q} --frame {input.frame:q}"
        " --mesh-image {input.image:q} --target-cylindrical {input.cylindrical:q} --sampler {params.sampler}"
        " --out {output.correspondence:q} 2> {log:q}"


rule topology:
    input:
        source=source_neutral,
        correspondence=pair_file("correspondence.npz"),
    output:
        source=pair_file("topology/source_reduced.obj"),
        target=pair_file("topology/target_resampled.obj"),
        kept=pair_file("topology/kept.npy"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/topology.log"),
    shell:
        "python -m stages.topology --source-mesh {input.source:q} --correspondence {input.correspondence:q}"
        " --out-source {output.source:q} --out-target {output.target:q} --out-index-map {output.kept:q} 2> {log:q}"
