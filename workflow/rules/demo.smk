# Built-in inputs: the synthetic demo the project makes itself (config key
# `demo`), or a capture built from the ICT FaceKit model (`ict_capture`).

if config.get("demo"):

    rule demo_capture:
        output:
            neutral=CAPTURES_DIR / DEMO_CAPTURE / "neutral.obj",
            landmarks=CAPTURES_DIR / DEMO_CAPTURE / "landmarks.json",
            frames=CAPTURES[DEMO_CAPTURE][1] if DEMO_CAPTURE in CAPTURES else [],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "demo_capture.log",
        params:
            frames=DEMO_FRAMES,
            folder=CAPTURES_DIR,
        shell:
            "python -m stages.synthetic_face --captures-dir {params.folder:q} --frames {params.frames} 2> {log:q}"

    rule demo_targets:
        output:
            [TARGETS_DIR / t / f"neutral{s}" for t, s in DEMO_TARGETS.items()],
            [TARGETS_DIR / t / "landmarks.json" for t in DEMO_TARGETS],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "demo_targets.log",
        params:
            folder=TARGETS_DIR,
        shell:
            "python -m stages.synthetic_face --targets-dir {params.folder:q} 2> {log:q}"


if config.get("ict_capture") and not config.get("demo"):

    rule ict_capture:
        output:
            neutral=CAPTURES_DIR / ict_capture.CAPTURE / "neutral.obj",
            landmarks=CAPTURES_DIR / ict_capture.CAPTURE / "landmarks.json",
            frames=CAPTURES[ict_capture.CAPTURE][1] if ict_capture.CAPTURE in CAPTURES else [],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "ict_capture.log",
        params:
            ict=config["ict_capture"]["dir"],
            frames=config["ict_capture"].get("frames", 300),
            folder=CAPTURES_DIR,
        shell:
            "python -m stages.ict_capture --ict {params.ict:q} --captures-dir {params.folder:q}"
            " --frames {params.frames} 2> {log:q}"

    rule ict_targets:
        output:
            [TARGETS_DIR / t / "neutral.obj" for t in ict_capture.TARGETS],
            [TARGETS_DIR / t / "landmarks.json" for t in ict_capture.TARGETS],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "ict_targets.log",
        params:
            ict=config["ict_capture"]["dir"],
            folder=TARGETS_DIR,
        shell:
            "python -m stages.ict_capture --ict {params.ict:q} --targets-dir {params.folder:q} 2> {log:q}"
