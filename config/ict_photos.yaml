# 2D across people with a known answer (stages/datasets/ict_photos.py): ICT FaceKit heads rendered as
# photos, five identities at six expressions (jaw open, blink, smile, brows, a look to the side, an
# open smile). Person A's expressions are mapped onto person B's neutral photo and scored against B's
# own render at the same weights; the landmarks (and the irises' centres) are exact, beside each photo.
# Run from the repository root:
#   snakemake --cores 2 --configfile config/ict_photos.yaml
# Built into ict_photos/. The same renders, scored by region (face, eyes, mouth): benchmarks/bench_2d.py.
inputs: ict_photos
ict_facekit_dir: ../shared/data/ict-facekit
results_dir: results_ict_photos
method: [vtc, eri]
pairs:
  - {capture: actor_001, target: person_003}
  - {capture: actor_003, target: person_005}
  - {capture: actor_005, target: person_007}
  - {capture: actor_007, target: person_009}
  - {capture: actor_009, target: person_001}
  - {capture: actor_001, target: person_005}
  - {capture: actor_003, target: person_007}
  - {capture: actor_005, target: person_009}
