# Running the workflow on a SLURM cluster, through Snakemake's executor plugin
# (pip install snakemake-executor-plugin-slurm):
#
#   snakemake --profile workflow/profiles/slurm
#
# Each rule declares what it needs (mem_mb, runtime in minutes, one thread);
# cheap rules run on the submitting host (localrules in workflow/rules/common.smk).
# The frame jobs form the group `frames`: group-components packs several of them
# into one submission so a 300-frame capture does not flood the queue (with
# frames_per_job 25 and 4 per group: 3 submissions per target).
executor: slurm
jobs: 50
latency-wait: 60
retries: 1
default-resources:
  mem_mb: 1000
  runtime: 30
  cpus_per_task: 1
group-components:
  - frames=4
# Clusters without SLURM accounting: add --slurm-status-command squeue (needs a long
# MinJobAge in slurm.conf). Clusters that need an account: set slurm_account here,
# e.g.  default-resources: {slurm_account: myproject}
