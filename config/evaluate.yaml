# The evaluation over the ICT FaceKit model (stages/datasets/ict_evaluation.py), built
# into evaluation/: two actors with the expressions whose answer is known, onto four
# targets (the first actor remeshed: a self-mapping; one identity on the model's mesh;
# one remeshed to triangles; one to quads), all three 3D methods, each scored against
# the target's reference (stages/evaluation/metrics.py). Run from the repository root:
#   snakemake --cores 2 --configfile config/evaluate.yaml
#   snakemake --configfile config/evaluate.yaml --report results_evaluation/report.html
# The table is results_evaluation/evaluation.md (docs/evaluation.md shows it).
inputs: ict_evaluation
ict_facekit_dir: ../shared/data/ict-facekit
results_dir: results_evaluation
method: [vtc, deformation_transfer, expression_cloning]
picture_frames: [e2_blink, e4_lips_closed_jaw_open, e8_mixed]
