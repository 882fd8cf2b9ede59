# Your settings. Every key, its default and its meaning: config/README.md
# (generated from workflow/schemas/config.schema.yaml, where the defaults live).
# With nothing set, the workflow runs the built-in demo (inputs: demo).
# Override any key on the command line: snakemake --cores 2 --config key=value
#
# Your own captures and characters, for example:
#   inputs: folders
#   captures_dir: /data/captures
#   targets_dir: /data/characters
{}
