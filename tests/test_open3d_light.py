"""Open3D imported without its plotly/dash web viewers (ocular_skill.perception.open3d_light), in fresh processes:
the first import of open3d happens once per process."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("dash", reason="the stand-ins matter only where Open3D's viewers are installed")


def run(code: str, **env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k != "OCULAR_OPEN3D_VIEWERS"}
    out = subprocess.run([sys.executable, "-c", code], env={**clean, **env}, capture_output=True, text=True,
                         check=True, timeout=120)
    return out.stdout.strip()


LOADED = "import sys; print(sorted(m for m in ('dash', 'plotly', 'flask', 'werkzeug') if m in sys.modules))"


def test_the_skill_imports_open3d_without_the_viewers_and_its_3d_descriptors_work():
    code = ("import numpy as np\n"
            "from ocular_skill.config import ShapeConfig\n"
            "from ocular_skill.perception.features3d import shape_descriptors\n"
            f"{LOADED}\n"
            "pts = np.random.default_rng(0).normal(size=(400, 3)) * 0.05\n"
            "d = shape_descriptors(pts, ShapeConfig())\n"
            "print(d.shape[1], bool(np.isfinite(d).all()))\n")
    assert run(code).splitlines() == ["[]", "33 True"]


def test_a_later_import_of_dash_is_the_real_one_and_the_viewer_says_why_it_is_missing():
    code = ("from ocular_skill.perception.open3d_light import open3d as o3d\n"
            "import dash, plotly.graph_objects\n"
            "print(type(dash.Dash).__name__, hasattr(plotly.graph_objects, 'Figure'))\n"
            "try:\n"
            "    o3d.visualization.draw_plotly([])\n"
            "except RuntimeError as e:\n"
            "    print('RuntimeError', 'OCULAR_OPEN3D_VIEWERS' in str(e))\n")
    assert run(code).splitlines() == ["type True", "RuntimeError True"]


def test_already_imported_viewers_or_the_switch_leave_open3d_as_it_is():
    code = f"from ocular_skill.perception.open3d_light import open3d\n{LOADED}"
    assert "dash" in run(code, OCULAR_OPEN3D_VIEWERS="1")
    assert "dash" in run("import dash\n" + code)
