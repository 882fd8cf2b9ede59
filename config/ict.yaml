# A 300-frame capture built from the ICT FaceKit model onto two other
# identities, one remeshed (stages/datasets/ict_capture.py), built into ict/.
# Run from the repository root:
#   snakemake --cores 2 --configfile config/ict.yaml
# The model is not part of this project: ict_facekit_dir points at it.
inputs: ict_capture
ict_facekit_dir: ../shared/data/ict-facekit
results_dir: results_ict
