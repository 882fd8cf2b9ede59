"""Regenerate docs/benchmarks.md and the tables of docs/evaluation.md from measured files.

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
and stderr says so. The text between ``<!-- 2D summary: begin -->`` and
``<!-- 2D summary: end -->`` is replaced by the 2D figures the prose there
discusses, from ``bench_2d.json`` in ``--results``.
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

from stages.core.files import write_text_atomically  # noqa: E402
from stages.evaluation import table  # noqa: E402

BEGIN = "<!-- evaluation table: begin -->"
END = "<!-- evaluation table: end -->"
BEGIN_2D = "<!-- 2D summary: begin -->"
END_2D = "<!-- 2D summary: end -->"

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


TEXT_COLUMNS = ("capture", "target", "method", "rows")  # the rest of evaluation.csv is numbers


def evaluation_table(csv_path: Path) -> str:
    """The workflow's own table (stages/evaluation/table.py) from its CSV, which leaves out the solve
    times: the same for two runs."""
    with csv_path.open(newline="", encoding="utf-8") as file:
        rows = [
            {k: v if k in TEXT_COLUMNS or v == "" else float(v) for k, v in row.items()}
            for row in csv.DictReader(file)
        ]
    rows.sort(key=lambda r: (r["capture"], r["target"], r["method"]))
    columns = [c for c in table.COLUMNS_3D + table.COLUMNS_2D if any(r.get(c[0], "") != "" for r in rows)]
    note = "<!-- generated by `python benchmarks/report.py` from evaluation.csv: do not edit -->"
    return note + "\n\n" + table.markdown(rows, columns)


def rendered_summary(known: dict) -> str:
    """A rendered known answer's table (bench_2d), per expression: VTC's face against ERI's and the
    warp's and its eyes against the warp's (mean over the pairs, the worst pair in brackets)."""
    index = {name: k for k, name in enumerate(known["columns"])}
    by = {(row[0], row[1]): row for row in known["rows"]}

    def face(expression, method):
        row = by[expression, method]
        return f"{row[index['face PSNR mean']]:.2f} ({row[index['face PSNR worst']]:.2f})"

    rows = []
    for expression in dict.fromkeys(row[0] for row in known["rows"]):
        vtc, eri, warp = (by[expression, m] for m in ("vtc", "eri", "warp"))
        ahead = vtc[index["face PSNR mean"]] - eri[index["face PSNR mean"]]
        rows.append([expression.replace("_", " "), face(expression, "vtc"), face(expression, "eri"),
                     face(expression, "warp"), f"{ahead:+.2f}", f"{vtc[index['eyes PSNR mean']]:.2f}",
                     f"{warp[index['eyes PSNR mean']]:.2f}"])  # fmt: skip
    return markdown_table(["expression", "VTC face", "ERI face", "warp face", "VTC - ERI", "VTC eyes",
                           "warp eyes"], rows)  # fmt: skip


def summary_2d(result: dict) -> str:
    """bench_2d's figures that docs/evaluation.md discusses: the rendered known answer (rendered_summary)
    at 384 px and, where measured (bench_2d --full-size), larger; per London Set size, the self-maps'
    means and on how many people VTC is ahead of ERI."""
    figures = result["figures"]
    known = figures.get("rendered_known_answer", {"columns": [], "rows": []})  # not without the ICT data
    parts = [
        f"Rendered heads across people, PSNR (dB) in the face and the eyes, the mean over the pairs (the "
        f"worst pair), {result['date'][:10]}:",
        rendered_summary(known),
    ]
    for name, large in figures.items():  # bench_2d --full-size: the same at a larger size
        if name.startswith("rendered_known_answer_"):
            parts += [large["title"].split(":")[0] + ":", rendered_summary(large)]
    london = []
    for size in ("311x419", "1350x1350"):
        if f"self_map_scores_{size}" not in figures:
            continue
        scores = figures[f"self_map_scores_{size}"]
        columns = scores["columns"]
        vtc_at, eri_at = columns.index("VTC PSNR"), columns.index("ERI PSNR")
        means = {row[0]: row[1] for row in figures[f"self_map_means_{size}"]["rows"]}
        ahead = sum(row[vtc_at] > row[eri_at] for row in scores["rows"])
        london.append([size.replace("x", " x "), means["vtc"], means["eri"], means["warp"],
                       f"{ahead} of {len(scores['rows'])}"])  # fmt: skip
    self_maps = markdown_table(["size", "VTC", "ERI", "warp", "people where VTC is ahead"], london)
    note = "<!-- generated by `python benchmarks/report.py` from bench_2d.json: do not edit -->"
    return "\n\n".join([
        note,
        *parts,
        "London Set self-maps, PSNR (dB) in the face, the mean over the people:",
        self_maps,
    ])  # fmt: skip


def replace_between_markers(text: str, table: str, begin: str = BEGIN, end: str = END) -> str:
    start, stop = text.find(begin), text.find(end)
    if start < 0 or stop < start:
        raise ValueError(f"the markers {begin} and {end} are missing or out of order")
    return text[: start + len(begin)] + "\n" + table + "\n" + text[stop:]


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
    bench_2d = args.results / "bench_2d.json"
    if bench_2d.is_file() and evaluation_md.is_file():
        summary = summary_2d(json.loads(bench_2d.read_text(encoding="utf-8")))
        text = replace_between_markers(evaluation_md.read_text(encoding="utf-8"), summary, BEGIN_2D, END_2D)
        changed = write_text(evaluation_md, text)
        print(f"{evaluation_md}: 2D summary {'written' if changed else 'unchanged'} from {bench_2d}")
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
