# A built input set (config `inputs`: demo, ict_capture, ict_evaluation, london_evaluation) is
# written by one job into its own folder (stages/datasets/registry.py); the user's folders
# (inputs: folders) are only ever read.

if INPUTS.command is not None:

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
