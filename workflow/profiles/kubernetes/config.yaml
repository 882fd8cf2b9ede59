# Documentation only (not tested here): the workflow on Kubernetes through
# Snakemake's executor plugin (pip install snakemake-executor-plugin-kubernetes
# and a storage plugin, for example snakemake-storage-plugin-s3):
#
#   snakemake --profile workflow/profiles/kubernetes --default-storage-prefix s3://my-bucket/faces
#
# Kubernetes pods share no file system, so inputs and results live in object
# storage; the container image must hold this project and its dependencies
# (pip install -e . plus the Mesa/Vulkan packages that .ci/run installs).
executor: kubernetes
jobs: 50
default-storage-provider: s3
kubernetes-namespace: default
container-image: REPLACE-with-your-image-holding-this-project
default-resources:
  mem_mb: 1000
  runtime: 30
  cpus_per_task: 1
group-components:
  - frames=4
