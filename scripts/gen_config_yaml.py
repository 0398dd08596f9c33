#!/usr/bin/env python3
"""Regenerate config/ocular.yaml from the dataclasses and their inline comments in ocular_skill/config.py.

Run from the repository root after changing a tunable; tests/test_config.py checks the two agree.
"""

import ast
import re
from pathlib import Path


def yaml_value(value: object) -> str:
    """A default as it reads in YAML: tuples as flow lists, booleans lower-case, strings quoted."""
    if isinstance(value, tuple):
        return "[" + ", ".join(map(str, value)) + "]"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    return str(value)


def main() -> None:
    src = Path("ocular_skill/config.py").read_text()
    lines = src.splitlines()
    classes = {n.name: n for n in ast.parse(src).body if isinstance(n, ast.ClassDef)}
    out = [
        "# ocular_skill configuration: every tunable with its default (mirrors ocular_skill/config.py).",
        "# Any subset may be set in your own file: `ocular ... --config my.yaml`; unknown keys are errors.",
        "",
    ]
    for stmt in classes["OcularConfig"].body:
        if not (isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name)):
            continue
        cls = classes[ast.unparse(stmt.annotation)]
        out.append(f"{stmt.target.id}:  # {ast.get_docstring(cls)}")
        for field in cls.body:
            if isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name) and field.value is not None:
                match = re.search(r"#\s*(.*)$", lines[field.lineno - 1])
                comment = f"  # {match.group(1)}" if match else ""
                out.append(f"  {field.target.id}: {yaml_value(ast.literal_eval(field.value))}{comment}")
        out.append("")
    Path("config/ocular.yaml").write_text("\n".join(out).rstrip() + "\n")
    from ocular_skill.ros import params  # the ROS parameter file mirrors the same dataclasses

    params.main(["--write"])


if __name__ == "__main__":
    main()
