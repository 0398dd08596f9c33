"""Open3D without its web viewers: ``from ocular_skill.perception.open3d_light import open3d as o3d``.

``import open3d`` imports ``open3d.visualization.draw_plotly``, which imports plotly and dash (and with it Flask
and Werkzeug) for a browser viewer the skill never opens: 31 of the 70 MB of RSS that importing Open3D adds to
the tree's process (numpy imported before; ``import open3d`` alone 70 MB, with the viewers' modules stood in for
38 MB), where the skill and its calibration worker have 400 MB at 100 objects x 10 views (issue 12). The skill
uses normals, neighbour search and FPFH (:mod:`~ocular_skill.perception.features3d`).

So the first import of Open3D in a process, if it is this module's, stands in for ``dash`` and ``plotly`` (and
``plotly.graph_objects``) while ``open3d`` imports, then takes them out of ``sys.modules`` again: a later
``import dash`` or ``import plotly`` gets the real packages. Only ``open3d.visualization.draw_plotly`` and its
siblings are left without them; calling one raises an error saying why. Where Open3D, dash or plotly are
already imported, nothing is stood in for; ``OCULAR_OPEN3D_VIEWERS=1`` imports Open3D as it is.
"""

from __future__ import annotations

import importlib
import os
import sys
import types
from typing import TYPE_CHECKING, Any

VIEWER_MODULES = ("dash", "plotly", "plotly.graph_objects")
"""What ``open3d.visualization.draw_plotly`` imports at import time and the skill never uses."""

ENV_FULL = "OCULAR_OPEN3D_VIEWERS"


class _StandIn(types.ModuleType):
    """A module whose every attribute is another stand-in, and which refuses to be used."""

    def __getattr__(self, name: str) -> _StandIn:
        if name.startswith("__"):
            raise AttributeError(name)
        return _StandIn(f"{self.__name__}.{name}")

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        raise RuntimeError(f"{self.__name__} is not loaded: ocular_skill imported Open3D without its plotly/dash "
                           f"web viewers (set {ENV_FULL}=1 before the first import of open3d to have them)")


def _load() -> types.ModuleType:
    if "open3d" in sys.modules or os.environ.get(ENV_FULL, "").strip().lower() in ("1", "true", "yes", "on"):
        return importlib.import_module("open3d")
    stood_in = [name for name in VIEWER_MODULES if name not in sys.modules]
    if len(stood_in) < len(VIEWER_MODULES):  # one of them is really imported already: change nothing
        return importlib.import_module("open3d")
    for name in stood_in:
        sys.modules[name] = _StandIn(name)
    try:
        return importlib.import_module("open3d")
    finally:
        for name in stood_in:
            if isinstance(sys.modules.get(name), _StandIn):
                del sys.modules[name]


if TYPE_CHECKING:
    import open3d
else:
    open3d = _load()
