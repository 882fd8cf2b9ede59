"""One table over every pair and method: the summaries of stages/evaluation/metrics.py and the solve times.

A pair's frames and its shape set (a capture's ``shapes/``) are rows of their
own, the latter of kind ``shapes`` with its worst shape where references are
given. Writes CSV (every summary figure; no times, so two runs give the same file),
Markdown and HTML (the chosen columns below, and milliseconds per frame from
the transfer jobs' timing files: the one column that changes between runs).

    python -m stages.evaluation.table --metrics M.json ... [--timing T.json ...]
        --out-csv E.csv --out-markdown E.md --out-html E.html
"""

from __future__ import annotations

import argparse
import csv
import html
import io
import json
from collections import defaultdict
from pathlib import Path

from stages.core.cli import exit_now, run_stage
from stages.core.files import write_text_atomically

# (summary key, column title, format); a column shows only where some row has the figure
COLUMNS_3D = [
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
]
BASELINES = ("deformation_transfer", "expression_cloning", "eri")
COLUMNS_2D = [("psnr", "PSNR (dB)", "{:.2f}"), ("ssim", "SSIM", "{:.3f}")]


def read_timing(paths: list[Path]) -> dict[tuple[str, str, str], float]:
    """Mean solve milliseconds per frame by (capture, target, method), from the paths' folders:
    ``<results>/<capture>/<target>/[<baseline>/]timing/<chunk>.json``."""
    seconds = defaultdict(list)
    for path in paths:
        folder = path.parent.parent
        if folder.name in BASELINES:
            key = (folder.parent.parent.name, folder.parent.name, folder.name)
        else:
            key = (folder.parent.name, folder.name, "vtc")
        seconds[key] += json.loads(path.read_text())["seconds"]
    return {key: 1000 * sum(s) / len(s) for key, s in seconds.items() if s}


def table_rows(documents: list[dict]) -> list[dict]:
    """One row per document: a pair's frames, or its shape set (``rows: shapes``, with its worst shape)."""
    rows = []
    for d in sorted(documents, key=lambda d: (d["capture"], d["target"], d["method"], d.get("rows", ""))):
        row = {"capture": d["capture"], "target": d["target"], "method": d["method"]}
        row["rows"] = d.get("rows", "frames")
        row |= d["summary"]
        scored = [f for f in d.get("frames", []) if "reference_mean" in f]
        if row["rows"] == "shapes" and scored:
            worst = max(scored, key=lambda f: f["reference_mean"])
            row["worst_shape"] = f"{worst['frame']} ({worst['reference_mean']:.2%})"
        rows.append(row)
    return rows


def cell(value, fmt: str) -> str:
    if value is None or value == "":
        return "—"
    return fmt.format(int(value)) if fmt == "{:d}" else fmt.format(value)


def chosen_columns(rows: list[dict], timing: dict) -> list[tuple[str, str, str]]:
    columns = [c for c in COLUMNS_3D + COLUMNS_2D if any(c[0] in r for r in rows)]
    if any(r.get("rows") == "shapes" for r in rows):  # shape sets beside frames: say which a row scores
        columns.insert(0, ("rows", "rows", "{}"))
    if any("worst_shape" in r for r in rows):
        columns.append(("worst_shape", "worst shape", "{}"))
    if timing:
        columns.append(("ms_per_frame", "ms / frame", "{:.1f}"))
    return columns


def markdown(rows: list[dict], columns) -> str:
    head = ["capture", "target", "method", *(title for _, title, _ in columns)]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for row in rows:
        cells = [row["capture"], row["target"], row["method"], *(cell(row.get(k), f) for k, _, f in columns)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def html_table(rows: list[dict], columns) -> str:
    head = "".join(
        f"<th>{html.escape(t)}</th>" for t in ["capture", "target", "method", *(c[1] for c in columns)]
    )
    body = ""
    for row in rows:
        cells = [row["capture"], row["target"], row["method"], *(cell(row.get(k), f) for k, _, f in columns)]
        body += "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>\n"
    style = (
        "table{border-collapse:collapse;font-family:sans-serif}td,th{border:1px solid #999;padding:3px 8px}"
    )
    return f"<!DOCTYPE html><html><head><meta charset='utf-8'><style>{style}</style></head><body>" \
        f"<table><tr>{head}</tr>\n{body}</table></body></html>\n"  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.evaluation.table", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--metrics", required=True, nargs="+", type=Path)
    parser.add_argument("--timing", nargs="*", type=Path, default=[])
    parser.add_argument("--out-csv", required=True, type=Path)
    parser.add_argument("--out-markdown", required=True, type=Path)
    parser.add_argument("--out-html", required=True, type=Path)

    def work(args: argparse.Namespace) -> None:
        rows = table_rows([json.loads(p.read_text()) for p in args.metrics])
        timing = read_timing(args.timing)
        fields = list(dict.fromkeys(k for r in rows for k in r))
        text = io.StringIO()
        writer = csv.DictWriter(text, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        write_text_atomically(args.out_csv, text.getvalue())
        for row in rows:
            if row["rows"] == "frames":
                row["ms_per_frame"] = timing.get((row["capture"], row["target"], row["method"]))
        columns = chosen_columns(rows, timing)
        write_text_atomically(args.out_markdown, markdown(rows, columns))
        write_text_atomically(args.out_html, html_table(rows, columns))

    return run_stage(parser, argv, work, errors=(OSError, KeyError, ValueError))


if __name__ == "__main__":
    exit_now(main())
