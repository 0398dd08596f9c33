"""The behaviour-tree machinery: the node-type registry, the clock-aware built-ins, the YAML loader and
:func:`~ocular_skill.tree.subtree.create_subtree`. The skill's own node types live in
:mod:`ocular_skill.behaviours`."""
