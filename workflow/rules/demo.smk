# The built-in demo: synthetic inputs the project makes itself (config key `demo`).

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
