# The workflow's default profile: Snakemake reads it for every run of this
# Snakefile (override with --workflow-profile none).
#
# A run killed hard (SIGKILL, power loss) leaves Snakemake's directory lock
# and half-finished jobs behind; with these two settings the same command
# simply resumes, recomputing only what was unfinished. The price: do not run
# two Snakemake processes on one results folder at the same time.
nolock: true
rerun-incomplete: true
# A failed job prints its log, where the stage says what is wrong and what to do.
show-failed-logs: true
