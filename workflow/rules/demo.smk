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


    rule demo_photos:
        output:
            CAPTURES_DIR / DEMO_PHOTO_CAPTURE / "neutral.png",
            CAPTURES_DIR / DEMO_PHOTO_CAPTURE / "landmarks.json",
            CAPTURES[DEMO_PHOTO_CAPTURE][1] if DEMO_PHOTO_CAPTURE in CAPTURES else [],
            [f.with_suffix(".landmarks.json") for f in CAPTURES.get(DEMO_PHOTO_CAPTURE, (None, []))[1]],
            TARGETS_DIR / DEMO_PHOTO_TARGET / "neutral.png",
            TARGETS_DIR / DEMO_PHOTO_TARGET / "landmarks.json",
            demo_photo_references(with_landmarks=True),
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "demo_photos.log",
        params:
            captures=CAPTURES_DIR,
            targets=TARGETS_DIR,
        shell:
            "python -m stages.synthetic_face --photos --captures-dir {params.captures:q}"
            " --targets-dir {params.targets:q} > {log:q} 2>&1"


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


if config.get("ict_evaluation") and not config.get("demo") and not config.get("ict_capture"):
    from stages import ict_evaluation

    rule ict_evaluation_captures:
        output:
            [p for neutral, frames in ict_evaluation.capture_paths(CAPTURES_DIR).values() for p in [neutral, *frames]],
            [CAPTURES_DIR / c / "landmarks.json" for c in ict_evaluation.ACTORS],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "ict_evaluation_captures.log",
        params:
            ict=config["ict_evaluation"]["dir"],
            folder=CAPTURES_DIR,
        shell:
            "python -m stages.ict_evaluation --ict {params.ict:q} --captures-dir {params.folder:q} 2> {log:q}"

    rule ict_evaluation_targets:
        output:
            list(ict_evaluation.target_paths(TARGETS_DIR).values()),
            [TARGETS_DIR / t / "landmarks.json" for t in ict_evaluation.TARGETS],
            [p for paths in ict_evaluation.reference_paths(CAPTURES_DIR, TARGETS_DIR).values() for p in paths],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "ict_evaluation_targets.log",
        params:
            ict=config["ict_evaluation"]["dir"],
            folder=TARGETS_DIR,
        shell:
            "python -m stages.ict_evaluation --ict {params.ict:q} --targets-dir {params.folder:q} 2> {log:q}"


if config.get("london_evaluation") and not (config.get("demo") or config.get("ict_capture") or config.get("ict_evaluation")):
    from stages import london_evaluation

    _people = config["london_evaluation"]["people"]

    rule london_evaluation_captures:
        output:
            [p for neutral, frames in london_evaluation.capture_paths(CAPTURES_DIR, _people).values() for p in [neutral, *frames]],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "london_evaluation_captures.log",
        params:
            london=config["london_evaluation"]["dir"],
            people=_people,
            folder=CAPTURES_DIR,
        shell:
            "python -m stages.london_evaluation --london {params.london:q} --people {params.people:q}"
            " --captures-dir {params.folder:q} 2> {log:q}"

    rule london_evaluation_targets:
        output:
            list(london_evaluation.target_paths(TARGETS_DIR, _people).values()),
            [p for paths in london_evaluation.reference_paths(TARGETS_DIR, _people).values() for p in paths],
        conda:
            CONDA_ENV
        log:
            RESULTS / "logs" / "london_evaluation_targets.log",
        params:
            london=config["london_evaluation"]["dir"],
            people=_people,
            folder=TARGETS_DIR,
        shell:
            "python -m stages.london_evaluation --london {params.london:q} --people {params.people:q}"
            " --targets-dir {params.folder:q} 2> {log:q}"
