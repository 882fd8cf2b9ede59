# Facial expression analogy (Song et al.): capture folders in, USD animations out.
# Configuration: config/config.yaml (keys and defaults in config/README.md). Run: snakemake --cores 2

from pathlib import Path


# Your settings, found beside this file whatever the working directory (-d); the defaults
# live in workflow/schemas/config.schema.yaml. --configfile and --config override key by key.
configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


# `snakemake --report report.html`: the figures, pictures and tables of workflow/rules/evaluate.smk.
report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/inputs.smk"
include: "workflow/rules/correspondence.smk"
include: "workflow/rules/transfer.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/rig.smk"
include: "workflow/rules/evaluate.smk"


rule all:
    input:
        all_results(),
    default_target: True


onsuccess:
    print(run_summary())
