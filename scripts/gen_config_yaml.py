#!/usr/bin/env python3
"""Regenerate config/ocular.yaml from the dataclasses and their inline comments in ocular_skill/config.py.

Run from the repository root after changing a tunable; tests/test_config.py checks the two agree."""
import ast
import re

src = open('ocular_skill/config.py').read()
tree = ast.parse(src)
lines = src.splitlines()
sections = {}
classes = {n.name: n for n in tree.body if isinstance(n, ast.ClassDef)}
top = classes['OcularConfig']
out = ["# ocular_skill configuration: every tunable with its default (mirrors ocular_skill/config.py).",
       "# Any subset may be set in your own file: `ocular ... --config my.yaml`; unknown keys are errors.", ""]
for stmt in top.body:
    if isinstance(stmt, ast.AnnAssign):
        sec = stmt.target.id; cls = classes[ast.unparse(stmt.annotation)]
        doc = ast.get_docstring(cls)
        out.append(f"{sec}:  # {doc}")
        for s in cls.body:
            if isinstance(s, ast.AnnAssign):
                line = lines[s.lineno-1]
                m = re.search(r"#\s*(.*)$", line)
                comment = m.group(1) if m else ""
                val = ast.literal_eval(s.value)
                if isinstance(val, tuple): val = "[" + ", ".join(map(str, val)) + "]"
                elif isinstance(val, bool): val = str(val).lower()
                elif isinstance(val, str): val = f'"{val}"'
                out.append(f"  {s.target.id}: {val}" + (f"  # {comment}" if comment else ""))
        out.append("")
open('config/ocular.yaml','w').write("\n".join(out).rstrip()+"\n")
