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


rule check_video:
    """A capture given as one video, checked once, on the other core while it is unpacked, rather than
    per chunk of the frames the unpacking writes: its neutral, and the video's frame size against the
    neutral's. Those frames are the workflow's own PNGs, which stages.analogy2d reads and checks again.
    bench_video's 300 frames, ddce1c3 and this alternating, cold: the 12 chunk checks took 9.8
    job-seconds and the first analogy jobs started 8.7 s into the run; with this check (0.2-0.3 s)
    they start at 4.4-6.3 s, and the runs took 176.0, 152.1 and 131.9 s against 184.8, 162.7 and
    142.0 s, with every result file the same."""
    input:
        neutral=source_neutral,
        video=lambda w: INPUTS.video_captures[w.capture],
        landmarks=lambda w: photo_landmark_files(w.capture, []),
    output:
        capture_file("checks/video.json"),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/check_video.log"),
    shell:
        "python -m stages.check_inputs --neutral {input.neutral:q} --video {input.video:q}"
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


# A pair's correspondence (paper Sect. V) is one chain of stages, each a script that reads and writes
# files: the alignment, the target's cylindrical projection, its mesh image, the resampling (then, with
# `correspondence: refined`, the refinement: every source vertex matched, no slide) and the topology
# correction. Each needs the one before, so no rerun needs only part of the chain: they run as one job,
# in one process (stages/one_process.py). As five jobs each imported its libraries again: ICT's whole
# head 6.4-6.9 s against 4.0-4.2 s, the files byte-identical.
REFINED = config["correspondence"] == "refined"
CORRESPONDENCE_STAGES = [
    "stages.align --source-landmarks {input.source_landmarks:q} --target-mesh {input.target:q}"
    " --target-landmarks {input.target_landmarks:q} --out-transform {output.transform:q}"
    " --out-mesh {output.aligned:q} --out-landmarks {output.aligned_landmarks:q}",
    "stages.cylindrical --mesh {output.aligned:q} --frame-landmarks {input.source_landmarks:q}"
    " --out-mesh {output.cylindrical:q}",
    "stages.mesh_image --cylindrical-mesh {output.cylindrical:q} --frame {input.frame:q}"
    " --width {params.width} --out {output.image:q} --coverage {output.coverage:q}",
    "stages.resample --source-mesh {input.source:q} --source-landmarks {input.source_landmarks:q}"
    " --target-mesh {output.aligned:q} --target-landmarks {output.aligned_landmarks:q} --frame {input.frame:q}"
    " --mesh-image {output.image:q} --target-cylindrical {output.cylindrical:q} --sampler {params.sampler}"
    " --out {output.correspondence:q}",
    *(["stages.refine --source-mesh {input.source:q} --source-landmarks {input.source_landmarks:q}"
       " --target-mesh {output.aligned:q} --target-landmarks {output.aligned_landmarks:q}"
       " --paper-correspondence {output.correspondence:q} --out {output.refined:q}"
       " --report {output.refinement:q} --picture {output.slide:q}"] if REFINED else []),
    "stages.topology --source-mesh {input.source:q}"
    f" --correspondence {{output.{'refined' if REFINED else 'correspondence'}:q}}"
    " --out-source {output.reduced:q} --out-target {output.resampled:q} --out-index-map {output.kept:q}",
]  # fmt: skip


rule correspondence:
    input:
        source=source_neutral,
        source_landmarks=rules.source_landmarks.output.landmarks,
        target=target_neutral,
        target_landmarks=rules.target_landmarks.output.landmarks,
        frame=rules.cylindrical_source.output.frame,
    output:
        transform=pair_file("alignment.json"),
        aligned=pair_file("target_aligned.obj"),
        aligned_landmarks=pair_file("landmarks/target_aligned.json"),
        cylindrical=pair_file("cylindrical/target.obj"),
        image=pair_file("mesh_image.exr"),
        extent=pair_file("mesh_image.exr.json"),
        coverage=pair_file("mesh_image_coverage.png"),
        correspondence=pair_file("correspondence.npz"),
        report=pair_file("correspondence.json"),
        reduced=pair_file("topology/source_reduced.obj"),
        resampled=pair_file("topology/target_resampled.obj"),
        kept=pair_file("topology/kept.npy"),
        **({"refined": pair_file("correspondence_refined.npz"), "refinement": pair_file("refinement.json"),
            "slide": pair_file("refinement_slide.png")} if REFINED else {}),
    conda:
        CONDA_ENV
    log:
        pair_file("logs/correspondence.log"),
    params:
        width=config["mesh_image_width"],
        sampler=config["sampler"],
    resources:
        mem_mb=2000,
        runtime=20,
    shell:
        "python -m stages.one_process " + " --then ".join(CORRESPONDENCE_STAGES) + " > {log:q} 2>&1"
