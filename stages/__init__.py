"""Facial expression analogy (Song et al.) as stage scripts that read and write files.

    stages/<stage>.py    what a workflow rule runs, one paper step per file: a pure core and
                         `main(argv)`, run as `python -m stages.<stage>`
    stages/core/         the shared core the stages use (VTC, solvers, mesh and image files,
                         the landmarks schema, atomic writes, the command-line runner)
    stages/evaluation/   metrics, pictures and the evaluation table
    stages/datasets/     the demo and the ICT FaceKit / London Set builders, and the registry
                         of where a run's inputs come from
    stages/chain.py      the whole correspondence chain in one process, for tests and benchmarks

Imports go downwards only (tests/test_layout.py): stages, evaluation and datasets use the core,
never each other's stages; the core uses nothing above it.
"""
