# Configuration of the workflow; every key is documented in config/README.md and
# checked against workflow/schemas/config.schema.yaml. Override any key with
#   snakemake --cores 2 --config key=value
# The defaults run the built-in synthetic demo.

# Where the inputs are and where results go (relative paths: from the working directory).
captures_dir: demo/captures
targets_dir: demo/targets
results_dir: results

# true: the workflow first writes the synthetic demo capture and targets into
# captures_dir and targets_dir (only while they do not exist yet).
demo: true

# Which (capture, target) pairs to compute: "all" (every capture onto every
# target), or a list of {capture: NAME, target: NAME}.
pairs: all

# Animation.
fps: 30
meters_per_unit: 0.01   # the inputs' unit in metres (0.01: centimetres)
up_axis: Y

# Stages.
frames_per_job: 25        # frames solved by one job (one Python start-up, one factorization)
mesh_image_width: 2048    # pixels across the mesh image; the height follows the aspect (2048: 1.8 s on llvmpipe)
sampler: mesh_image       # mesh_image (the paper's) or exact (ray casting on the target)
output_topology: target   # target: results on the target's own mesh; source: on the reduced source mesh
method: vtc               # vtc (the paper's); baselines: deformation_transfer or expression_cloning (3D), eri (2D); or a list of them

# Evaluation (stages/metrics.py, stages/pictures.py; `snakemake --report report.html` gathers them).
metrics: true             # figures of every result per frame, and <results_dir>/evaluation.md over all pairs
pictures: true            # shaded views, error heat maps and side-by-side sheets of the pictured frames
preview: false            # true: also an MP4 of every 3D result sequence (a render per frame: ~0.3 s each here)
picture_frames: auto      # auto: a quarter, half and three quarters into each capture; or a list of frame names
