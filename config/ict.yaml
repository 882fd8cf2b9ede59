# A 300-frame capture built from the ICT FaceKit model onto two other
# identities, one remeshed (stages/datasets/ict_capture.py), built into ict/.
# Run from the repository root:
#   snakemake --cores 2 --configfile config/ict.yaml
# The model is not part of this project: ict_facekit_dir points at it.
inputs: ict_capture
ict_facekit_dir: ../shared/data/ict-facekit
results_dir: results_ict
# A long capture's jobs hold 50 frames, not the default 25: each job starts Python, factors the
# target's system and sets up its parts once, so from empty results on 2 cores this runs about a
# fifth faster (`python benchmarks/bench_workflow.py`: docs/benchmarks.md, bench_workflow). An edited
# frame reruns its job's 50.
frames_per_job: 50
