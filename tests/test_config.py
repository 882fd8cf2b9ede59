"""Every default lives in the schema: config/README.md is generated from it, and the stages' own
command-line defaults (for running a stage by hand) agree with it."""

from __future__ import annotations

import argparse
import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())["properties"]


def test_config_readme_is_generated_from_the_schema():
    run = subprocess.run(
        [sys.executable, str(ROOT / "workflow" / "scripts" / "config_readme.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    documented = re.findall(r"^\| `(\w+)` \|", (ROOT / "config" / "README.md").read_text(), re.M)
    assert documented == list(SCHEMA)


def test_no_rule_keeps_a_default_of_its_own():
    """Rules read config[key] (the schema filled it in), never config.get(key, default)."""
    for path in sorted((ROOT / "workflow" / "rules").glob("*.smk")) + [ROOT / "Snakefile"]:
        assert "config.get(" not in path.read_text(), path.name


def test_the_settings_file_restates_no_default():
    settings = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    assert settings == {}


class Parsed(Exception):
    def __init__(self, parser):
        self.parser = parser


def option_defaults(module: str, argv: list[str]) -> dict[str, object]:
    """The defaults of a stage's options, read from its parser (its main() is stopped at parsing)."""

    def capture(parser, args=None, namespace=None):
        raise Parsed(parser)

    original = argparse.ArgumentParser.parse_args
    argparse.ArgumentParser.parse_args = capture
    try:
        importlib.import_module(module).main(argv)
    except Parsed as parsed:
        parser = parsed.parser
    finally:
        argparse.ArgumentParser.parse_args = original
    actions = list(parser._actions)
    for action in parser._actions:  # and those of its subcommands
        if isinstance(action, argparse._SubParsersAction):
            actions += [a for sub in action.choices.values() for a in sub._actions]
    return {action.dest: action.default for action in actions}


@pytest.mark.parametrize(
    "module, option, key",
    [
        ("stages.mesh_image", "width", "mesh_image_width"),
        ("stages.resample", "sampler", "sampler"),
        ("stages.retarget", "topology", "output_topology"),
        ("stages.retarget", "method", "method"),
        ("stages.usd_export", "fps", "fps"),
        ("stages.usd_export", "meters_per_unit", "meters_per_unit"),
        ("stages.usd_export", "up_axis", "up_axis"),
        ("stages.evaluation.pictures", "fps", "fps"),
        ("stages.datasets.ict_capture", "frames", "ict_capture_frames"),
    ],
)
def test_a_stage_run_by_hand_defaults_to_the_workflows_default(module, option, key):
    defaults = option_defaults(module, [])
    assert defaults[option] == SCHEMA[key]["default"]
