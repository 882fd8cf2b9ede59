# Facial expression analogy (Song et al.): capture folders in, USD animations out.
# Configuration: config/config.yaml (keys in config/README.md). Run: snakemake --cores 2

from pathlib import Path


# The defaults, found beside this file whatever the working directory (-d);
# --configfile and --config override them key by key.
configfile: str(Path(workflow.basedir) / "config" / "config.yaml")


# `snakemake --report report.html`: the figures, pictures and tables of workflow/rules/evaluate.smk.
report: "workflow/report/workflow.rst"


include: "workflow/rules/common.smk"
include: "workflow/rules/demo.smk"
include: "workflow/rules/correspondence.smk"
include: "workflow/rules/transfer.smk"
include: "workflow/rules/export.smk"
include: "workflow/rules/evaluate.smk"


rule all:
    input:
        all_results(),
    default_target: True
