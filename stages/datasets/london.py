"""The 2D evaluation set (config/london.yaml): Face Research Lab London Set photos in the workflow's layout.

Each chosen person becomes a capture (``london_<id>``: the neutral photo and,
as its one frame, ``smile``: the smiling photo) and a target (``<id>``: the
neutral photo). A person's own target gets ``reference/london_<id>/smile.png``,
their smiling photo: mapping A's neutral-to-smile onto A's own neutral must
reproduce A's smile (the paper's Fig. 15). The photos are cropped to the
paper's aspect and scaled to its 311 x 419 pixels, and written as PNG; their
landmarks are detected by the workflow (MediaPipe FaceMesh). Photos: DeBruine
& Jones (2017), Face Research Lab London Set, CC BY 4.0; pictures made from
them must credit it.

    python -m stages.datasets.london --london ../shared/data/london-face-set --people 001 004 ...
        --captures-dir C --targets-dir T
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from stages.core.cli import exit_now, run_stage
from stages.core.image_io import ImageError, read_image, write_image

SIZE = (311, 419)  # the paper's photo size, width x height


def capture_name(person: str) -> str:
    return f"london_{person}"


def capture_paths(captures_dir: Path, people: list[str]) -> dict[str, tuple[Path, list[Path]]]:
    return {
        capture_name(p): (
            captures_dir / capture_name(p) / "neutral.png",
            [captures_dir / capture_name(p) / "frames" / "smile.png"],
        )
        for p in people
    }


def target_paths(targets_dir: Path, people: list[str]) -> dict[str, Path]:
    return {p: targets_dir / p / "neutral.png" for p in people}


def reference_paths(targets_dir: Path, people: list[str]) -> dict[tuple[str, str], list[Path]]:
    return {
        (capture_name(p), p): [targets_dir / p / "reference" / capture_name(p) / "smile.png"] for p in people
    }


def paper_sized(rgb: np.ndarray) -> np.ndarray:
    """The square photo cropped to the paper's aspect about its centre, then scaled to 311 x 419."""
    import cv2

    height, width = rgb.shape[:2]
    crop = int(round(height * SIZE[0] / SIZE[1]))
    left = (width - crop) // 2
    return cv2.resize(rgb[:, left : left + crop], SIZE, interpolation=cv2.INTER_AREA)


def write_set(london: Path, people: list[str], captures_dir: Path | None, targets_dir: Path | None) -> None:
    for person in people:
        neutral = paper_sized(read_image(london / "neutral_front" / f"{person}_03.jpg")[0])
        smile = paper_sized(read_image(london / "smiling_front" / f"{person}_08.jpg")[0])
        if captures_dir:
            folder = captures_dir / capture_name(person)
            write_image(folder / "neutral.png", neutral)
            write_image(folder / "frames" / "smile.png", smile)
        if targets_dir:
            write_image(targets_dir / person / "neutral.png", neutral)
            write_image(targets_dir / person / "reference" / capture_name(person) / "smile.png", smile)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stages.datasets.london", description=__doc__.split("\n")[0]
    )
    parser.add_argument(
        "--london", required=True, type=Path, help="the London Set folder (neutral_front/, ...)"
    )
    parser.add_argument("--people", required=True, nargs="+", help="person ids, e.g. 001 004")
    parser.add_argument("--captures-dir", type=Path)
    parser.add_argument("--targets-dir", type=Path)

    def work(args: argparse.Namespace) -> None:
        try:
            write_set(args.london, args.people, args.captures_dir, args.targets_dir)
        except ImageError as error:
            raise ImageError(f"{error} (is --london the Face Research Lab London Set folder?)") from None

    return run_stage(parser, argv, work, errors=(ImageError,))


if __name__ == "__main__":
    exit_now(main())
