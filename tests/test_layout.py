"""The layout keeps its promise: stages use the core, never each other; the core uses nothing above it.

stages/<stage>.py     what a rule runs: one paper step per file      imports stages.core
stages/core/          shared core (VTC, solvers, files, schemas)     imports stages.core only
stages/evaluation/    metrics, pictures, tables                      imports stages.core, stages.evaluation
stages/datasets/      the demo and the ICT / London builders         imports stages.core, stages.datasets
stages/chain.py       the whole correspondence chain in one process  the one module that imports stages
                      (tests and benchmarks; no rule runs it)
stages/one_process.py stages one after another in one process        names them at run time, imports none
"""

from __future__ import annotations

import ast
from pathlib import Path

STAGES = Path(__file__).resolve().parents[1] / "stages"


def module_name(path: Path, stages: Path) -> str:
    parts = path.relative_to(stages.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, stages: Path) -> set[str]:
    """Every stages.* module a file imports, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "stages":
            for alias in node.names:  # `from stages import x` may name a module
                candidate = f"{node.module}.{alias.name}"
                is_module = (stages.parent / Path(*candidate.split("."))).with_suffix(".py").is_file()
                found.add(candidate if is_module else node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "stages"}
    return found


def layer(module: str) -> str:
    """core, evaluation, datasets, chain, or stage (a module a rule runs)."""
    parts = module.split(".")
    if len(parts) == 1:
        return "package"
    return parts[1] if parts[1] in ("core", "evaluation", "datasets", "chain") else "stage"


ALLOWED = {
    "core": {"core"},
    "stage": {"core"},
    "evaluation": {"core", "evaluation"},
    "datasets": {"core", "datasets"},
    "chain": {"core", "stage"},
    "package": set(),
}


def violations(stages: Path) -> list[str]:
    broken = []
    for path in sorted(stages.rglob("*.py")):
        module = module_name(path, stages)
        for imported in sorted(imported_modules(path, stages)):
            if imported in ("stages", "stages.core", "stages.evaluation", "stages.datasets"):
                continue  # the packages themselves hold nothing
            if layer(imported) not in ALLOWED[layer(module)]:
                broken.append(f"{module} ({layer(module)}) imports {imported} ({layer(imported)})")
    return broken


def test_imports_go_only_downwards():
    assert violations(STAGES) == []


def test_every_stage_is_a_script_with_main():
    """A file directly in stages/ is what a rule (or a user) runs: `python -m stages.<stage>`."""
    for path in sorted(STAGES.glob("*.py")):
        if path.name in ("__init__.py", "chain.py"):
            continue
        source = path.read_text()
        assert "def main(argv" in source and 'if __name__ == "__main__":' in source, path.name


def test_the_check_catches_each_kind_of_violation(tmp_path):
    stages = tmp_path / "stages"
    files = {
        "__init__.py": "",
        "align.py": "from stages.core.vtc import VTCSolver\n",
        "resample.py": "def f():\n    from stages.align import similarity\n",  # stage -> stage, lazily
        "core/__init__.py": "",
        "core/vtc.py": "from stages import align\n",  # core -> stage
        "evaluation/__init__.py": "",
        "evaluation/metrics.py": "import stages.datasets.demo\n",  # evaluation -> datasets
        "datasets/__init__.py": "",
        "datasets/demo.py": "from stages.core import vtc\n",  # allowed
    }
    for name, text in files.items():
        (stages / name).parent.mkdir(parents=True, exist_ok=True)
        (stages / name).write_text(text)
    assert violations(stages) == [
        "stages.core.vtc (core) imports stages.align (stage)",
        "stages.evaluation.metrics (evaluation) imports stages.datasets.demo (datasets)",
        "stages.resample (stage) imports stages.align (stage)",
    ]


def test_open3d_comes_without_its_web_visualizer():
    """Every job that casts a ray imports Open3D; through stages.core.open3d_lite it does not load Plotly
    and Dash with it (0.31 s of the import), and nothing imports Open3D another way."""
    import subprocess
    import sys

    check = "import sys; from stages.core.open3d_lite import o3d; o3d.t.geometry.RaycastingScene(); "
    check += "print(sorted(m for m in ('plotly', 'dash') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=STAGES.parent)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
    direct = []
    for path in sorted(STAGES.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "open3d" for a in node.names):
                direct.append(path.name)
            elif isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "open3d":
                direct.append(path.name)
    assert direct == ["open3d_lite.py"]


def test_the_usd_export_of_an_animation_imports_no_scipy(tmp_path):
    """Writing a mesh's frames with their normals needs numpy and pxr alone (core.vtc.VertexNormals):
    scipy's import was 0.3 s of the stage's 1.0 s."""
    import subprocess
    import sys

    import numpy as np

    from stages.core.mesh_io import write_mesh
    from tests.meshes import quad_grid

    template = quad_grid()
    write_mesh(template, tmp_path / "template.obj")
    frames = template.vertices + np.zeros((2, 1, 1))
    np.savez(tmp_path / "points.npz", names=np.array(["f0", "f1"]), points=frames)
    arguments = ["--template", str(tmp_path / "template.obj"), "--points", str(tmp_path / "points.npz")]
    arguments += ["--out", str(tmp_path / "animation.usdc")]
    check = f"import sys; from stages.usd_export import main; main({arguments!r}); "
    check += "print(sorted(m for m in sys.modules if m.startswith('scipy')))"
    done = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, cwd=STAGES.parent)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "animation.usdc").is_file()
    assert done.stdout.strip().splitlines()[-1] == "[]"
