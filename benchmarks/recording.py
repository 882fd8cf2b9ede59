"""Each benchmark's figures as one JSON file, which ``benchmarks/report.py`` turns into docs/benchmarks.md.

A file holds the benchmark's name, the command that produced it, the date, the
machine, the wall time, and ``figures``: named numbers (a number, a string or
null) and named tables (``{"title", "columns", "rows"}``), in the order the
benchmark measured them. Numbers are rounded as the console prints them.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from stages.core.files import write_text_atomically

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"


def add_out_argument(parser: argparse.ArgumentParser, name: str) -> None:
    """``--out``: where the JSON goes (default ``benchmarks/results/<name>.json``)."""
    default = RESULTS / f"{name}.json"
    parser.add_argument(
        "--out", type=Path, default=default, help=f"the figures as JSON (default {default.relative_to(ROOT)})"
    )


class Figures:
    """The figures of one benchmark run, written as JSON by ``write``."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.figures: dict[str, object] = {}
        self.started = time.perf_counter()

    def number(self, name: str, value) -> None:
        self._new(name)
        self.figures[name] = value

    def table(self, name: str, title: str, columns: list[str]) -> list[list]:
        """A new table; append its rows (one value per column) to the list returned."""
        self._new(name)
        rows: list[list] = []
        self.figures[name] = {"title": title, "columns": list(columns), "rows": rows}
        return rows

    def _new(self, name: str) -> None:
        if name in self.figures:
            raise ValueError(f"{self.name}: figure {name!r} recorded twice")

    def write(self, path: Path) -> Path:
        data = {
            "benchmark": self.name,
            "command": command_line(),
            "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "machine": {
                "platform": platform.platform(),
                "processor": platform.processor() or platform.machine(),
                "cpu_count": os.cpu_count(),
                "python": platform.python_version(),
            },
            "wall_s": round(time.perf_counter() - self.started, 1),
            "figures": _plain(self.figures),
        }
        write_json(path, data)
        print(f"figures written to {_shown(path)}")
        return path


def command_line() -> str:
    """How this benchmark was started, as one would type it in the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script_name = script.relative_to(ROOT).as_posix()
    except ValueError:
        script_name = str(script)
    return shlex.join(["python", script_name, *sys.argv[1:]])


def write_json(path: Path, data: dict) -> None:
    write_text_atomically(path, dumps(data) + "\n")


def dumps(value, indent: str = "") -> str:
    """JSON indented by two spaces, but a list of plain values (a table row) on one line."""
    inner = indent + "  "
    if isinstance(value, dict) and value:
        items = [
            f"{inner}{json.dumps(str(k), ensure_ascii=False)}: {dumps(v, inner)}" for k, v in value.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + indent + "}"
    if isinstance(value, list) and any(isinstance(v, dict | list) for v in value):
        return "[\n" + ",\n".join(inner + dumps(v, inner) for v in value) + "\n" + indent + "]"
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def _plain(value):
    """JSON-safe: NumPy scalars to Python numbers, infinities to "inf", NaN to null."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if hasattr(value, "dtype"):  # a NumPy scalar; a float32 by its own shortest repr, not widened
        value = float(str(value)) if value.dtype.kind == "f" else value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def _shown(path: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)
