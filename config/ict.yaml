# A 300-frame capture built from the ICT FaceKit model onto two other
# identities, one remeshed (stages/ict_capture.py). Run from the repository root:
#   snakemake --cores 2 --configfile config/ict.yaml
# The model is not part of this project: `ict_capture.dir` points at it.
demo: false
ict_capture:
  dir: ../shared/data/ict-facekit
  frames: 300
captures_dir: ict/captures
targets_dir: ict/targets
results_dir: results_ict
frames_per_job: 25
