"""The built-in synthetic session: a person teaching and showing objects to a Kinect-like RGB-D camera.

``session`` (:func:`~ocular_skill.sim.session.generate_session`) puts together ``script`` (timeline, truth,
motion, skeleton tracker), ``body``, ``objects`` (with ``patterns``, their procedural textures), ``room`` and
``sensor``, rendered by ``render`` (the z-buffered canvas) from ``shapes`` lit by ``shading``.
"""
