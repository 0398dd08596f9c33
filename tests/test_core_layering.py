"""The core imports nothing above it (README, Architecture): every top-level module and every module of
``perception/`` imported in a fresh interpreter loads no module of the layers above (behaviours, tree, messages, bag,
sim, replay, testing, evaluation, cli, ros) and neither py_trees nor rclpy. So a direct pipeline, and the tests of
the core, run without the tree or ROS."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import ocular_skill

ABOVE = ("behaviours", "tree", "messages", "bag", "sim", "replay", "testing", "evaluation", "cli", "ros")

CHECK = f"""
import importlib, json, pathlib, sys
import ocular_skill
root = pathlib.Path(ocular_skill.__file__).parent
names = [f"ocular_skill.{{p.stem}}" for p in sorted(root.glob("*.py")) if p.stem not in ("__init__", "__main__")]
names += [f"ocular_skill.perception.{{p.stem}}" for p in sorted((root / "perception").glob("*.py"))
          if p.stem != "__init__"]
above = tuple(f"ocular_skill.{{layer}}" for layer in {ABOVE!r}) + ("py_trees", "rclpy")
def from_above(module):  # the layer itself or a module under it, not a name that merely starts alike
    return any(module == a or module.startswith(a + ".") for a in above)
loaded = {{}}
for name in names:  # each module's own imports: those an earlier one loaded are not counted again
    before = set(sys.modules)
    importlib.import_module(name)
    bad = sorted(m for m in set(sys.modules) - before if from_above(m))
    if bad:
        loaded[name] = bad
print(json.dumps({{"package": ocular_skill.__file__, "checked": len(names), "loaded": loaded}}))
"""


def test_no_core_module_imports_a_layer_above_it_or_py_trees_or_rclpy() -> None:
    # the package this test process imported, not whichever checkout the working directory or an editable install
    # would give a fresh interpreter
    root = Path(ocular_skill.__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(root), os.environ.get("PYTHONPATH"))))}
    run = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, timeout=300, check=False,
                         cwd=root, env=env)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert Path(report["package"]).resolve() == Path(ocular_skill.__file__).resolve()
    assert report["checked"] > 30  # the top level and perception/, not an empty glob
    assert report["loaded"] == {}, f"core modules importing from above: {report['loaded']}"
