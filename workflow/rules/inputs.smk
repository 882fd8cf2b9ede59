# A built input set (config `inputs`: demo, ict_capture, ict_evaluation, london_evaluation) is
# written by one job into its own folder (stages/datasets/registry.py); the user's folders
# (inputs: folders) are only ever read.

if INPUTS.command is not None:

    localrules:
        build_inputs,

    rule build_inputs:
        output:
            INPUTS.built,
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "build_inputs.log",
        params:
            command=INPUTS.command,
        shell:
            "{params.command} > {log:q} 2>&1"


# A capture given as one USD file (frames.usd: time-sampled points) is unpacked into frame files
# under the results, never beside the capture (stages/usd_capture.py); a checkpoint, so that the
# jobs that read those frames wait for it.
checkpoint usd_capture:
    input:
        lambda w: INPUTS.usd_captures[w.capture],
    output:
        directory(capture_file("usd_frames")),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/usd_capture.log"),
    shell:
        "python -m stages.usd_capture --capture {input:q} --out-dir {output:q} 2> {log:q}"


# A photo capture given as one video (frames.mp4) is unpacked into photos, each with its landmarks
# tracked and smoothed over time, under the results (stages/video_capture.py); a checkpoint, like a
# USD capture's.
checkpoint video_capture:
    input:
        lambda w: INPUTS.video_captures[w.capture],
    output:
        directory(capture_file("video_frames")),
    conda:
        CONDA_ENV
    log:
        capture_file("logs/video_capture.log"),
    shell:
        "python -m stages.video_capture --video {input:q} --out-dir {output:q} 2> {log:q}"
