# The 2D evaluation on the Face Research Lab London Set (stages/datasets/london.py): each
# person's neutral-to-smile onto their own neutral (the paper's Fig. 15; their smiling photo
# is the reference) and onto other people's, by VTC and by expression ratio images.
# Run from the repository root (the landmarks are detected):
#   snakemake --cores 2 --configfile config/london.yaml
# Photos: DeBruine & Jones (2017), Face Research Lab London Set, CC BY 4.0.
# Built into london/.
inputs: london_evaluation
london_set_dir: ../shared/data/london-face-set
london_people: ["001", "002", "004", "006", "009", "012"]
results_dir: results_london
method: [vtc, eri]
pairs:
  - {capture: london_001, target: "001"}
  - {capture: london_002, target: "002"}
  - {capture: london_004, target: "004"}
  - {capture: london_006, target: "006"}
  - {capture: london_009, target: "009"}
  - {capture: london_012, target: "012"}
  - {capture: london_001, target: "004"}
  - {capture: london_004, target: "001"}
  - {capture: london_002, target: "009"}
  - {capture: london_012, target: "006"}
