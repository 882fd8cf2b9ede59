# Input checks -> landmarks (landmarks.json, else detected) -> alignment -> cylindrical projection ->
# mesh image -> resampling -> topology correction (paper Sect. V-A). What depends on one side alone
# (checks, landmarks, parts, the source's cylinder) is a job per capture or per target, not per pair:
# at 10 captures onto 4 targets that is 40 and 16 jobs where it was 160 and 160.


rule check_frames:
    """A chunk of a capture's frames, checked before any heavy work (stages/check_inputs.py)."""
    input:
        neutral=source_neutral,
        frames=chunk_frames,
        # a photo capture's landmark files are checked here too (inside the photo)
        landmarks=lambda w: photo_landmark_files(w.capture, chunk_frames(w)) if is_photo(source_neutral(w)) else [],
    output:
        capture_file("checks/{chunk}.json"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/check_{chunk}.log"),
    shell:
        "python -m stages.check_inputs --neutral {input.neutral:q} --frames {input.frames:q}"
        " --out {output:q} 2> {log:q}"


rule check_target:
    input:
        neutral=target_neutral,
    output:
        target_file("checked.json"),
    conda:
        CONDA_ENV
    log:
        target_file("logs/check.log"),
    shell:
        "python -m stages.check_inputs --neutral {input.neutral:q} --out {output:q} 2> {log:q}"


rule source_landmarks:
    input:
        # Every frame is checked before any heavy work; ancient: a frame edit re-checks its
        # chunk without rerunning the correspondence, which depends on the neutral only.
        checked=lambda w: [ancient(p) for p in capture_checks(w)],
        mesh=source_neutral,
        landmarks=lambda w: given_landmarks(source_neutral(w)),
    output:
        landmarks=capture_file("landmarks.json"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/landmarks.log"),
    params:
        landmarks=lambda w: landmarks_beside(source_neutral(w)),
    shell:
        "python -m stages.landmarks3d --mesh {input.mesh:q} --landmarks {params.landmarks:q}"
        " --out {output.landmarks:q} > {log:q} 2>&1"


use rule source_landmarks as target_landmarks with:
    input:
        checked=rules.check_target.output,
        mesh=target_neutral,
        landmarks=lambda w: given_landmarks(target_neutral(w)),
    output:
        landmarks=target_file("landmarks.json"),
    log:
        target_file("logs/landmarks.log"),
    params:
        landmarks=lambda w: landmarks_beside(target_neutral(w)),


rule source_landmark_picture:
    """The landmarks as used, marked on a front render: a job of its own, beside the correspondence
    rather than before it (the render is the slow part of a landmark edit's rerun)."""
    input:
        mesh=source_neutral,
        landmarks=rules.source_landmarks.output.landmarks,
    output:
        capture_file("landmarks.png"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/landmark_picture.log"),
    shell:
        "python -m stages.landmarks3d --mesh {input.mesh:q} --landmarks {input.landmarks:q}"
        " --picture {output:q} > {log:q} 2>&1"


use rule source_landmark_picture as target_landmark_picture with:
    input:
        mesh=target_neutral,
        landmarks=rules.target_landmarks.output.landmarks,
    output:
        target_file("landmarks.png"),
    log:
        target_file("logs/landmark_picture.log"),


rule target_parts:
    """The target's parts and their roles (stages/parts.py): parts.json beside it, else detected."""
    input:
        mesh=target_neutral,
        landmarks=rules.target_landmarks.output.landmarks,
        given=lambda w: INPUTS.exists_or_built([target_neutral(w).with_name("parts.json")]),
    output:
        target_file("parts.json"),
    conda:
        CONDA_ENV
    log:
        target_file("logs/parts.log"),
    params:
        given=lambda w: target_neutral(w).with_name("parts.json"),
    shell:
        "python -m stages.parts --mesh {input.mesh:q} --landmarks {input.landmarks:q} --parts {params.given:q}"
        " --out {output:q} 2> {log:q}"


use rule target_parts as source_parts with:
    input:
        mesh=source_neutral,
        landmarks=rules.source_landmarks.output.landmarks,
        given=lambda w: INPUTS.exists_or_built([source_neutral(w).with_name("parts.json")]),
    output:
        capture_file("parts.json"),
    log:
        capture_file("logs/parts.log"),
    params:
        given=lambda w: source_neutral(w).with_name("parts.json"),


rule align:
    input:
        source_landmarks=rules.source_landmarks.output.landmarks,
        target=target_neutral,
        target_landmarks=rules.target_landmarks.output.landmarks,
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
        landmarks=rules.source_landmarks.output.landmarks,
    output:
        mesh=capture_file("cylindrical/source.obj"),
        frame=capture_file("cylindrical/frame.json"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/cylindrical.log"),
    shell:
        "python -m stages.cylindrical --mesh {input.mesh:q} --frame-landmarks {input.landmarks:q}"
        " --out-mesh {output.mesh:q} --out-frame {output.frame:q} 2> {log:q}"


rule cylindrical_target:
    input:
        mesh=rules.align.output.mesh,
        landmarks=rules.source_landmarks.output.landmarks,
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
        mesh=rules.cylindrical_target.output[0],
        frame=rules.cylindrical_source.output.frame,
    output:
        image=pair_file("mesh_image.exr"),
        extent=pair_file("mesh_image.exr.json"),
        coverage=pair_file("mesh_image_coverage.png"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/mesh_image.log"),
    params:
        width=config["mesh_image_width"],
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.mesh_image --cylindrical-mesh {input.mesh:q} --frame {input.frame:q}"
        " --width {params.width} --out {output.image:q} --coverage {output.coverage:q} > {log:q} 2>&1"


rule resample:
    input:
        source=source_neutral,
        source_landmarks=rules.source_landmarks.output.landmarks,
        target=rules.align.output.mesh,
        target_landmarks=rules.align.output.landmarks,
        frame=rules.cylindrical_source.output.frame,
        image=rules.mesh_image.output.image,
        cylindrical=rules.cylindrical_target.output[0],
    output:
        correspondence=pair_file("correspondence.npz"),
        report=pair_file("correspondence.json"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/resample.log"),
    params:
        sampler=config["sampler"],
    shell:
        "python -m stages.resample --source-mesh {input.source:q} --source-landmarks {input.source_landmarks:q}"
        " --target-mesh {input.target:q} --target-landmarks {input.target_landmarks:q} --frame {input.frame:q}"
        " --mesh-image {input.image:q} --target-cylindrical {input.cylindrical:q} --sampler {params.sampler}"
        " --out {output.correspondence:q} 2> {log:q}"


rule refine:
    """Every source vertex matched on the target, no slide (correspondence: refined; stages/refine.py)."""
    input:
        source=source_neutral,
        source_landmarks=rules.source_landmarks.output.landmarks,
        target=rules.align.output.mesh,
        target_landmarks=rules.align.output.landmarks,
        paper=rules.resample.output.correspondence,
    output:
        correspondence=pair_file("correspondence_refined.npz"),
        report=pair_file("refinement.json"),
        picture=pair_file("refinement_slide.png"),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/refine.log"),
    resources:
        mem_mb=2000,
        runtime=10,
    shell:
        "python -m stages.refine --source-mesh {input.source:q} --source-landmarks {input.source_landmarks:q}"
        " --target-mesh {input.target:q} --target-landmarks {input.target_landmarks:q}"
        " --paper-correspondence {input.paper:q} --out {output.correspondence:q} --report {output.report:q}"
        " --picture {output.picture:q} 2> {log:q}"


# The correspondence topology correction and the transfer use: the paper's, or the refined one.
CORRESPONDENCE = {"paper": rules.resample.output.correspondence, "refined": rules.refine.output.correspondence}


rule topology:
    input:
        source=source_neutral,
        correspondence=CORRESPONDENCE[config["correspondence"]],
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
