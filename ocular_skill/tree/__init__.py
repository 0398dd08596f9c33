"""The behaviour-tree machinery, one module per concept:

- :mod:`~ocular_skill.tree.params`: parameter declarations (``Param``, ``REQUIRED``) and their coercion;
- :mod:`~ocular_skill.tree.conditions`: safe ``blackboard[key] <op> value`` conditions;
- :mod:`~ocular_skill.tree.nodetype`: ``NodeType``, what a tree file's ``type:`` stands for and how it is built;
- :mod:`~ocular_skill.tree.builtins`: the built-in py_trees composites, decorators and leaves;
- :mod:`~ocular_skill.tree.registry`: node types by name (built-ins, ``register``, entry points);
- :mod:`~ocular_skill.tree.loader`: trees from YAML; :mod:`~ocular_skill.tree.subtree`: ``create_subtree``.

The skill's own node types live in :mod:`ocular_skill.behaviours`."""
