"""launch/ocular.launch.py cannot run here (launch_ros has no wheel): check what it names by parsing it."""

from __future__ import annotations

import ast
import importlib.util
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from ocular_skill.ros.params import NODE_PARAMETERS, config_fields

REPO = Path(__file__).resolve().parent.parent
LAUNCH = REPO / "launch" / "ocular.launch.py"
BUILTIN_PARAMETERS = {"use_sim_time"}


def _calls(tree: ast.AST, name: str) -> list[ast.Call]:
    return [n for n in ast.walk(tree) if isinstance(n, ast.Call)
            and (getattr(n.func, "id", None) == name or getattr(n.func, "attr", None) == name)]


def _kw(call: ast.Call, key: str) -> ast.expr | None:
    return next((k.value for k in call.keywords if k.arg == key), None)


def _share_path(node: ast.expr) -> Path | None:
    """``os.path.join(share, "config", "x.yaml")`` -> config/x.yaml (relative to the package share)."""
    if isinstance(node, ast.Call) and ast.unparse(node.func) == "os.path.join":
        parts = [a.value for a in node.args[1:] if isinstance(a, ast.Constant)]
        if ast.unparse(node.args[0]) == "share" and len(parts) == len(node.args) - 1:
            return Path(*parts)
    return None


def _setup_py() -> ast.Call:
    (call,) = _calls(ast.parse((REPO / "setup.py").read_text()), "setup")
    return call


def _sources(node: ast.expr) -> list[str]:
    """A data_files source list: ``["a", "b"]``, ``glob("config/*.yaml")`` or a sum of them."""
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _sources(node.left) + _sources(node.right)
    if isinstance(node, ast.Call):  # glob("config/*.yaml")
        return sorted(str(p.relative_to(REPO)) for p in REPO.glob(node.args[0].value))
    return [ast.unparse(s).strip("f'\"").replace("{PACKAGE}", "ocular_skill") for s in node.elts]


def _installed_data_files() -> dict[str, list[str]]:
    """setup.py data_files as destination -> sources (globs expanded)."""
    out: dict[str, list[str]] = {}
    for elt in _kw(_setup_py(), "data_files").elts:
        dest_node, src_node = elt.elts
        dest = ast.unparse(dest_node).strip("f'\"").replace("{PACKAGE}", "ocular_skill")
        out[dest] = _sources(src_node)
    return out


def test_launch_file_names_the_package_executable_and_installed_files():
    tree = ast.parse(LAUNCH.read_text())
    (node,) = _calls(tree, "LifecycleNode")
    package = _kw(node, "package").value
    executable = _kw(node, "executable").value
    assert package == ET.parse(REPO / "package.xml").getroot().findtext("name") == "ocular_skill"
    assert _kw(node, "name").value == "ocular"
    entry = _kw(_setup_py(), "entry_points")
    console = next(v for k, v in zip(entry.keys, entry.values, strict=True) if k.value == "console_scripts")
    scripts = [ast.unparse(s).strip("f'\"").split("=")[0].strip() for s in console.elts]
    assert executable in scripts
    installed = _installed_data_files()
    assert f"scripts/{executable}" in installed["lib/ocular_skill"]  # where `ros2 run` / launch_ros look
    assert (REPO / "scripts" / executable).stat().st_mode & 0o111
    assert "launch/ocular.launch.py" in installed["share/ocular_skill/launch"]
    # every file the launch file points into the share directory exists and is installed there
    paths = [p for p in (_share_path(n) for n in ast.walk(tree) if isinstance(n, ast.expr)) if p is not None]
    assert {str(p) for p in paths} == {"config/ocular_ros.yaml"}
    for p in paths:
        assert (REPO / p).is_file(), p
        assert str(p) in installed[f"share/ocular_skill/{p.parent}"], p


def test_launch_file_parameters_exist():
    tree = ast.parse(LAUNCH.read_text())
    declared = {c.args[0].value for c in _calls(tree, "DeclareLaunchArgument")}
    used = {c.args[0].value for c in _calls(tree, "arg")}  # arg(name): LaunchConfiguration(name) performed
    assert used <= declared, f"launch arguments used but not declared: {used - declared}"
    names = set(_launch_module().launch_overrides("/t.yaml", "true", "false"))
    known = {p.name for p in NODE_PARAMETERS} | {f.name for f in config_fields()} | BUILTIN_PARAMETERS
    assert names and names <= known, f"unknown parameters: {names - known}"


def _launch_module():
    """The launch file as a module (its launch / launch_ros imports are inside the functions that need them)."""
    spec = importlib.util.spec_from_file_location("ocular_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_arguments_override_the_params_file_only_when_given():
    """A ``use_sim_time: true`` or ``tree:`` in the user's params file holds unless the launch argument is given."""
    overrides = _launch_module().launch_overrides
    assert overrides("", "", "") == {}
    assert overrides("/my/tree.yaml", " True ", "") == {"tree": "/my/tree.yaml", "use_sim_time": True}
    assert overrides("", "", "false") == {"autostart": False}
    with pytest.raises(ValueError, match="launch argument use_sim_time: expected true or false, got 'yes'"):
        overrides("", "yes", "")


def test_fastdds_profile_is_installed():
    assert "config/fastdds_shm.xml" in _installed_data_files()["share/ocular_skill/config"]
