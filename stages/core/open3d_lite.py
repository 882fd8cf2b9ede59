"""Open3D without its web visualizer, for the stages that ray-cast or render.

``import open3d`` imports ``open3d.visualization``, and through its
``draw_plotly`` module Plotly and Dash: 0.31 of the 0.68 s the import took
here (``python -X importtime``), paid by every job that casts a ray, and
``OPEN3D_DISABLE_WEB_VISUALIZER`` does not stop it. No stage draws with
Plotly, so that one module is put in place by a stand-in whose three
functions load the real module when first called. Import Open3D from here,
inside the function that uses it::

    from stages.core.open3d_lite import o3d
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

PLOTLY_MODULE = "open3d.visualization.draw_plotly"


def _real_plotly_module() -> types.ModuleType:
    """Open3D's own draw_plotly module, loaded in place of the stand-in."""
    package = importlib.util.find_spec("open3d").submodule_search_locations[0]
    spec = importlib.util.spec_from_file_location(
        PLOTLY_MODULE, Path(package) / "visualization" / "draw_plotly.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[PLOTLY_MODULE] = module
    spec.loader.exec_module(module)
    return module


def _stand_in() -> types.ModuleType:
    stand_in = types.ModuleType(
        PLOTLY_MODULE, "Open3D's draw_plotly, loaded on first call (stages.core.open3d_lite)"
    )
    for name in ("get_plotly_fig", "draw_plotly", "draw_plotly_server"):

        def call(*args, _name=name, **kwargs):
            return getattr(_real_plotly_module(), _name)(*args, **kwargs)

        call.__name__ = name
        setattr(stand_in, name, call)
    return stand_in


if "open3d" not in sys.modules:
    sys.modules.setdefault(PLOTLY_MODULE, _stand_in())

import open3d as o3d  # noqa: E402

__all__ = ["o3d"]
