# conda env create -f environment.yml && conda activate expression-analogy
# The same packages and lower bounds as pyproject.toml; pip provides the ones
# conda-forge lacks or ships older (pymeshlab, OpenImageIO wheels, cholespy,
# feral-solver).
name: expression-analogy
channels:
  - conda-forge
dependencies:
  - python=3.11  # Blender 4.2 as a module (the tests) exists for 3.11 only
  - numpy>=2.4
  - scipy>=1.17
  - snakemake-minimal>=9.27
  - pip
  - pip:
      - pymeshlab>=2025.7
      - open3d>=0.20
      - opencv-contrib-python-headless>=5.1
      - OpenImageIO>=3.2
      - usd-core>=26.11
      - cholespy>=2.2
      - "feral-solver>=0.22,<0.23"
      - ai-edge-litert>=2.4
      - -e .[dev]
