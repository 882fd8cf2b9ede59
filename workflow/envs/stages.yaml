# The software every rule runs (snakemake --use-conda builds it). The stage
# scripts themselves come from this repository: run from its root, or
# `pip install -e .` into the environment.
channels:
  - conda-forge
dependencies:
  - python>=3.11
  - numpy>=2.4
  - scipy>=1.17
  - pip
  - pip:
      - pymeshlab>=2025.7
      - open3d>=0.20
      - opencv-contrib-python-headless>=5.1
      - OpenImageIO>=3.2
      - usd-core>=26.11
      - cholespy>=2.2
      - "feral-solver>=0.22,<0.23"
