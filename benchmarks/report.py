"""Regenerate docs/benchmarks.md and the evaluation table of docs/evaluation.md from measured files.

    python benchmarks/report.py [--results benchmarks/results] [--docs docs] \\
        [--evaluation results_evaluation/evaluation.csv]

docs/benchmarks.md gets one section per benchmark script (``benchmarks/bench_*.py``):
what it measures (the script's docstring), its usage, and, from its JSON file
in ``--results`` (written by the script itself), the command, date, machine
and figures; a benchmark without a JSON file gets "not run yet". The page is
rewritten whole, so nothing in it is typed by hand.

In docs/evaluation.md, the text between ``<!-- evaluation table: begin -->``
and ``<!-- evaluation table: end -->`` is replaced by the table made from
``--evaluation`` (the ``evaluation.csv`` of ``snakemake --cores 2 --configfile
config/evaluate.yaml``); where that file is absent, the table is left as it is
and stderr says so.
"""

from __future__ import annotations

import argparse
import ast
import csv
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.recording import write_text_atomically  # noqa: E402

BEGIN = "<!-- evaluation table: begin -->"
END = "<!-- evaluation table: end -->"

# (CSV column, title, format); a column is shown only where some row has a value.
# The CSV leaves out the solve times, so the table is the same for two runs.
EVALUATION_COLUMNS = [
    ("E <0.1%", "E < 0.1 %", "{:.1%}"),
    ("E >=2%", "E ≥ 2 %", "{:.1%}"),
    ("reference_mean", "to reference (face h.)", "{:.2%}"),
    ("drift", "drift", "{:.2%}"),
    ("lid_difference_on_blinks", "lid gap diff. on blinks", "{:.3f}"),
    ("lid_difference_to_reference_on_blinks", "lid gap diff. to reference", "{:.3f}"),
    ("lips_difference", "lip gap diff.", "{:.3f}"),
    ("jaw_difference", "jaw diff.", "{:.3f}"),
    ("flipped_faces", "flipped", "{:d}"),
    ("source_flipped_faces", "flipped (source)", "{:d}"),
    ("collapsed_faces", "collapsed", "{:d}"),
    ("spikes", "spikes", "{:d}"),
    ("new_self_intersections", "new self-int.", "{:d}"),
    ("source_new_self_intersections", "new self-int. (source)", "{:d}"),
    ("psnr", "PSNR (dB)", "{:.2f}"),
    ("ssim", "SSIM", "{:.3f}"),
]


# --- docs/benchmarks.md ---------------------------------------------------------------------------


def describe(script: Path) -> tuple[str, list[str], str]:
    """The docstring of a benchmark script: its first line, its usage lines, the rest (Markdown)."""
    doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
    lines = doc.splitlines()
    summary = lines[0].strip() if lines else ""
    rest = lines[1:]
    while rest and not rest[0].strip():
        rest = rest[1:]
    usage = []
    while rest and (
        rest[0].startswith("    ") or (not rest[0].strip() and len(rest) > 1 and rest[1].startswith("    "))
    ):
        usage.append(rest.pop(0)[4:])
    prose = "\n".join(rest).strip()
    return markdown_text(summary), usage, markdown_text(prose)


def markdown_text(text: str) -> str:
    """reStructuredText literals (``x``) as Markdown code (`x`)."""
    return re.sub(r"``(.+?)``", r"`\1`", text)


def cell(value) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return str(value).replace("|", "\\|")


def markdown_table(columns: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(cell(c) for c in columns) + " |", "|" + " --- |" * len(columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def default_command(name: str) -> str:
    return f"python benchmarks/{name}.py"


def benchmark_section(name: str, script: Path | None, result: dict | None) -> str:
    parts = [f"## {name}"]
    if script is not None:
        summary, usage, prose = describe(script)
        parts.append(summary)
        if prose:
            parts.append(prose)
        if usage:
            parts.append("Usage:\n\n```sh\n" + "\n".join(usage) + "\n```")
    if result is None:
        parts.append(f"not run yet: `{default_command(name)}`")
        return "\n\n".join(parts)
    machine = result.get("machine", {})
    about = [f"{machine.get('cpu_count', '?')} CPUs"]
    about += [machine[k] for k in ("processor", "platform") if machine.get(k)]
    if machine.get("python"):
        about.append(f"Python {machine['python']}")
    parts.append(
        f"Measured with `{result.get('command', default_command(name))}` on {result.get('date', '?')}, "
        f"{', '.join(about)}; the run took {result.get('wall_s', '?')} s."
    )
    numbers = []
    for key, value in result.get("figures", {}).items():
        if isinstance(value, dict) and "columns" in value:
            if numbers:
                parts.append(markdown_table(["figure", "value"], numbers))
                numbers = []
            title = value.get("title") or key
            if value.get("rows"):
                parts.append(f"{markdown_text(title)}:\n\n" + markdown_table(value["columns"], value["rows"]))
            else:
                parts.append(f"{markdown_text(title)}: no rows.")
        else:
            numbers.append([key, value])
    if numbers:
        parts.append(markdown_table(["figure", "value"], numbers))
    return "\n\n".join(parts)


def benchmarks_page(benchmarks_dir: Path, results_dir: Path) -> str:
    scripts = {p.stem: p for p in sorted(benchmarks_dir.glob("bench_*.py"))}
    results = {}
    for path in sorted(results_dir.glob("*.json")):
        data = json.loads(path.read_text(encoding="utf-8"))
        results[data.get("benchmark", path.stem)] = data
    names = sorted(set(scripts) | set(results))
    head = [
        "# Benchmarks",
        "<!-- generated by `python benchmarks/report.py` from benchmarks/results/*.json: do not edit -->",
        "Each script `benchmarks/bench_<name>.py` prints its figures and writes them to "
        "`benchmarks/results/bench_<name>.json` (`--out` for another file); "
        "`python benchmarks/report.py` turns those files into this page. To refresh a section, "
        "run its command, then `python benchmarks/report.py`. Times depend on the machine and on "
        "what else runs on it: each section names the machine and date of its figures. "
        "The data (ICT FaceKit, London Set) is read from `../shared/data/`.",
        "\n".join(f"- [{name}](#{name})" for name in names),
    ]
    sections = [benchmark_section(n, scripts.get(n), results.get(n)) for n in names]
    return "\n\n".join(head + sections) + "\n"


# --- docs/evaluation.md -----------------------------------------------------------------------------


def evaluation_table(csv_path: Path) -> str:
    with csv_path.open(newline="", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    rows.sort(key=lambda r: (r.get("capture", ""), r.get("target", ""), r.get("method", "")))
    columns = [c for c in EVALUATION_COLUMNS if any(r.get(c[0], "") != "" for r in rows)]
    head = ["capture", "target", "method", *(title for _, title, _ in columns)]

    def value(text: str, fmt: str) -> str:
        if text in ("", None):
            return "—"
        number = float(text)
        return fmt.format(round(number)) if fmt == "{:d}" else fmt.format(number)

    body = [
        [r["capture"], r["target"], r["method"], *(value(r.get(k, ""), f) for k, _, f in columns)]
        for r in rows
    ]
    note = "<!-- generated by `python benchmarks/report.py` from evaluation.csv: do not edit -->"
    return note + "\n\n" + markdown_table(head, body)


def replace_between_markers(text: str, table: str) -> str:
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"the markers {BEGIN} and {END} are missing or out of order")
    return text[: start + len(BEGIN)] + "\n" + table + "\n" + text[end:]


def write_text(path: Path, text: str) -> bool:
    """Write atomically where the text changed; whether it did."""
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return False
    write_text_atomically(path, text)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--results", type=Path, default=ROOT / "benchmarks" / "results")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs")
    parser.add_argument("--evaluation", type=Path, default=ROOT / "results_evaluation" / "evaluation.csv")
    args = parser.parse_args(argv)

    page = args.docs / "benchmarks.md"
    changed = write_text(page, benchmarks_page(ROOT / "benchmarks", args.results))
    print(f"{page}: {'written' if changed else 'unchanged'}")

    evaluation_md = args.docs / "evaluation.md"
    if not args.evaluation.is_file():
        print(f"{args.evaluation}: not found; the table in {evaluation_md} is left as it is", file=sys.stderr)
        return 0
    if not evaluation_md.is_file():
        print(f"{evaluation_md}: not found; no evaluation table written", file=sys.stderr)
        return 1
    try:
        text = replace_between_markers(
            evaluation_md.read_text(encoding="utf-8"), evaluation_table(args.evaluation)
        )
    except (ValueError, KeyError, OSError) as error:
        print(f"{evaluation_md}: {error}", file=sys.stderr)
        return 1
    changed = write_text(evaluation_md, text)
    print(f"{evaluation_md}: evaluation table {'written' if changed else 'unchanged'} from {args.evaluation}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
