# Each chunk of frames is checked first (stages/check_inputs.py), then fans out
# in jobs of `frames_per_job`: each job factors the pair's VTC
# system once and solves its frames (paper Sect. IV). The rules are made per
# capture and chunk because a rule's output list must be known when it is
# defined; the target stays a wildcard.


for _capture in CAPTURES:
    for _k, _chunk in enumerate(chunks(_capture)):

        rule:
            name:
                f"check_{rule_id(_capture)}_{_k:03d}"
            input:
                neutral=CAPTURES[_capture][0],
                frames=_chunk,
                # a photo capture's landmark files are checked here too (inside the photo)
                landmarks=photo_landmark_files(_capture, _chunk) if is_photo(CAPTURES[_capture][0]) else [],
            output:
                capture_checks(_capture)[_k],
            conda:
                CONDA_ENV
            log:
                RESULTS / _capture / "logs" / f"check_{chunk_name(_k)}.log",
            shell:
                "python -m stages.check_inputs --neutral {input.neutral:q} --frames {input.frames:q}"
                " --out {output:q} 2> {log:q}"


# A method's rules write into method_dir(method) of the pair's folder (common.smk).
for _method in METHODS_FOR_MESHES:
    for _capture in (c for c in CAPTURES if not is_photo(CAPTURES[c][0])):
        for _k, _chunk in enumerate(chunks(_capture)):
            _base = str(RESULTS / _capture / "{target}")
            _out = f"{_base}/{method_dir(_method)}"

            rule:
                name:
                    f"transfer_{rule_id(method_dir(_method))}{rule_id(_capture)}_{_k:03d}"
                input:
                    checked=capture_checks(_capture)[_k],
                    neutral=CAPTURES[_capture][0],
                    frames=_chunk,
                    reduced=f"{_base}/topology/source_reduced.obj",
                    resampled=f"{_base}/topology/target_resampled.obj",
                    kept=f"{_base}/topology/kept.npy",
                    alignment=f"{_base}/alignment.json",
                    frame=f"{_base}/cylindrical/frame.json",
                    target=target_neutral,
                output:
                    frames=[f"{_out}frames/{f.stem}{{suffix}}" for f in _chunk],
                    points=f"{_out}points/{chunk_name(_k)}{{suffix}}.npz",
                    timing=f"{_out}timing/{chunk_name(_k)}{{suffix}}.json",
                conda:
                    CONDA_ENV
                log:
                    f"{_out}logs/transfer_{chunk_name(_k)}{{suffix}}.log",
                params:
                    out_dir=lambda w, output: str(Path(output.points).parent.parent / "frames"),
                    topology=config.get("output_topology", "target"),
                    method=_method,
                resources:
                    # from the inputs' sizes (stages/job_resources.py)
                    mem_mb=lambda w, c=_capture, n=len(_chunk): mesh_job(CAPTURES[c][0], TARGETS[w.target], n)["mem_mb"],
                    runtime=lambda w, c=_capture, n=len(_chunk): mesh_job(CAPTURES[c][0], TARGETS[w.target], n)["runtime"],
                group:
                    "frames"
                shell:
                    "python -m stages.retarget --source-neutral {input.neutral:q} --source-frames {input.frames:q}"
                    " --reduced-source {input.reduced:q} --resampled-target {input.resampled:q}"
                    " --index-map {input.kept:q} --target-neutral {input.target:q} --alignment {input.alignment:q}"
                    " --frame {input.frame:q} --out-dir {params.out_dir:q} --topology {params.topology}"
                    " --points-out {output.points:q} --timing-out {output.timing:q} --method {params.method}"
                    " 2> {log:q}"


# 2D (paper Sect. VI): photos of the capture onto a target photo, a job per chunk of frames.
for _method in METHODS_FOR_PHOTOS:
    for _capture in (c for c in CAPTURES if is_photo(CAPTURES[c][0])):
        for _k, _chunk in enumerate(chunks(_capture)):
            _base = str(RESULTS / _capture / "{target}")
            _out = f"{_base}/{method_dir(_method)}"

            rule:
                name:
                    f"analogy2d_{rule_id(method_dir(_method))}{rule_id(_capture)}_{_k:03d}"
                input:
                    checked=capture_checks(_capture)[_k],
                    checked_target=f"{_base}/checked_target.json",
                    neutral=CAPTURES[_capture][0],
                    frames=_chunk,
                    target=target_neutral,
                    landmarks=photo_landmark_files(_capture, _chunk),
                    target_landmarks=lambda w: given_landmarks(TARGETS[w.target]),
                output:
                    frames=[f"{_out}frames/{f.stem}.png" for f in _chunk],
                    landmarks=f"{_out}intermediates/landmarks/{chunk_name(_k)}_target.json",
                conda:
                    CONDA_ENV
                log:
                    f"{_out}logs/analogy2d_{chunk_name(_k)}.log",
                params:
                    out_dir=lambda w, output: str(Path(output.frames[0]).parent),
                    intermediates=lambda w, output: str(Path(output.frames[0]).parent.parent / "intermediates"),
                    method=_method,
                resources:
                    # from the photos' sizes (stages/job_resources.py)
                    mem_mb=lambda w, c=_capture, n=len(_chunk): photo_job(CAPTURES[c][0], TARGETS[w.target], n)["mem_mb"],
                    runtime=lambda w, c=_capture, n=len(_chunk): photo_job(CAPTURES[c][0], TARGETS[w.target], n)["runtime"],
                shell:
                    "python -m stages.analogy2d --source-neutral {input.neutral:q} --source-frames {input.frames:q}"
                    " --target-neutral {input.target:q} --out-dir {params.out_dir:q} --method {params.method}"
                    " --intermediates {params.intermediates:q} --target-landmarks-out {output.landmarks:q}"
                    " 2> {log:q}"
