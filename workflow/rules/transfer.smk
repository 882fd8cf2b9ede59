# The frames of a pair, in jobs of `frames_per_job` ({chunk}): a 3D job factors the pair's
# VTC system once and solves its frames (paper Sect. IV), then scores them where results are scored
# (stages/evaluation/metrics.py, a second stage of the same job and process, stages/one_process.py: a
# job of its own per chunk was 480 of 1,882 planned jobs at 10 captures x 300 frames x 4 targets); a 2D
# job maps its photos (Sect. VI).
# A job writes its frames into chunks/{chunk}/ (a rule's outputs cannot depend on the chunk), and
# `frames` links them all into frames/, where users find them; later rules read chunks/ themselves.


rule transfer:
    input:
        checked=lambda w: frames_checked(w.capture, w.chunk),
        neutral=source_neutral,
        frames=chunk_frames,
        reduced=rules.correspondence.output.reduced,
        resampled=rules.correspondence.output.resampled,
        kept=rules.correspondence.output.kept,
        alignment=rules.correspondence.output.transform,
        frame=rules.cylindrical_source.output.frame,
        target=target_neutral,
        target_parts=rules.target_parts.output[0],
        target_landmarks=rules.target_landmarks.output.landmarks,
        source_parts=rules.source_parts.output[0],
        source_landmarks=rules.source_landmarks.output.landmarks,
        jaw=given_jaw,
        references=lambda w: chunk_references(w) if SCORED_MESHES else [],
    output:
        frames=directory(method_file("chunks/{chunk}{suffix}")),
        points=method_file("points/{chunk}{suffix}.npz"),
        timing=method_file("timing/{chunk}{suffix}.json"),
        **({"scores": method_file("metrics/{chunk}{suffix}.json")} if SCORED_MESHES else {}),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_3D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/transfer_{chunk}{suffix}.log"),
    params:
        topology=config["output_topology"],
        method=lambda w: METHOD_OF_DIR[w.method_dir],
        correspondence=config["correspondence"],
        jaw=jaw_option,
        score=chunk_scoring,
    resources:
        # from the inputs' sizes (stages/core/job_resources.py), and the scoring's where it scores
        mem_mb=lambda w: transfer_job(w)["mem_mb"],
        runtime=lambda w: transfer_job(w)["runtime"],
    group:
        "frames"
    shell:
        "python -m stages.one_process"
        " stages.retarget --source-neutral {input.neutral:q} --source-frames {input.frames:q}"
        " --reduced-source {input.reduced:q} --resampled-target {input.resampled:q}"
        " --index-map {input.kept:q} --target-neutral {input.target:q} --alignment {input.alignment:q}"
        " --frame {input.frame:q} --out-dir {output.frames:q} --topology {params.topology}"
        " --points-out {output.points:q} --timing-out {output.timing:q} --method {params.method}"
        " --correspondence {params.correspondence}"
        " --target-parts {input.target_parts:q} --target-landmarks {input.target_landmarks:q}"
        " --source-parts {input.source_parts:q} --source-landmarks {input.source_landmarks:q} {params.jaw}"
        " {params.score} 2> {log:q}"


rule analogy2d:
    input:
        checked=lambda w: frames_checked(w.capture, w.chunk),
        checked_target=rules.check_target.output[0],
        neutral=source_neutral,
        frames=chunk_frames,
        target=target_neutral,
        landmarks=lambda w: photo_landmark_files(w.capture, chunk_frames(w)),
        target_landmarks=lambda w: given_landmarks(target_neutral(w)),
    output:
        frames=directory(method_file("chunks/{chunk}")),
        landmarks=method_file("intermediates/landmarks/{chunk}_target.json"),
    wildcard_constraints:
        method_dir="|".join(method_dir(m) for m in METHODS_2D),
    conda:
        CONDA_ENV
    log:
        method_file("logs/analogy2d_{chunk}.log"),
    params:
        intermediates=method_file("intermediates"),
        method=lambda w: METHOD_OF_DIR[w.method_dir],
        warped_pictures="" if config["pictures"] else " --no-warped-pictures",
    resources:
        # from the photos' sizes (stages/core/job_resources.py)
        mem_mb=lambda w: photo_job(source_neutral(w), target_neutral(w), len(chunk_frames(w)))["mem_mb"],
        runtime=lambda w: photo_job(source_neutral(w), target_neutral(w), len(chunk_frames(w)))["runtime"],
    shell:
        "python -m stages.analogy2d --source-neutral {input.neutral:q} --source-frames {input.frames:q}"
        " --target-neutral {input.target:q} --out-dir {output.frames:q} --method {params.method}"
        " --intermediates {params.intermediates:q}{params.warped_pictures}"
        " --target-landmarks-out {output.landmarks:q} 2> {log:q}"


rule frames:
    """A pair's result frames, in one folder: hard links to (or, across file systems, copies of) the
    files its jobs made. One cheap job per pair and method, whatever the count of frames: a job per
    frame was 12,000 Snakemake jobs at 10 captures of 300 frames onto 4 targets. Later rules read the
    jobs' own folders, so that an edited frame reruns what its chunk feeds and nothing else."""
    input:
        pair_job_folders,
    output:
        directory(method_file("frames")),
    conda:
        CONDA_ENV
    log:
        method_file("logs/frames.log"),
    shell:
        "python -m stages.collect_frames --out {output:q} {input:q} 2> {log:q}"


use rule frames as shapes with:
    input:
        shapes_job_folder,
    output:
        directory(method_file("shapes")),
    log:
        method_file("logs/shapes.log"),


rule animation_video:
    """A video capture's 2D result as one video too, at the capture's frame rate (stages/animation_video.py)."""
    input:
        frames=rules.frames.output[0],
        video=lambda w: checkpoints.video_capture.get(capture=w.capture).output[0],
    output:
        method_file("animation.mp4"),
    conda:
        CONDA_ENV
    log:
        method_file("logs/animation_video.log"),
    shell:
        "python -m stages.animation_video --frames-dir {input.frames:q} --video-info {input.video:q}/video.json"
        " --out {output:q} 2> {log:q}"
