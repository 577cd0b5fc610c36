"""Every parameter of the suite, from one table to a validated run configuration (pure).

No rclpy, and nothing of the model, the nodes or the tools (tests check it):

- :mod:`~psmeid_ros.params.spec`: :class:`ParamSpec`, the one validation of a value, and
  the closest-name suggestion of every "unknown name" message.
- :mod:`~psmeid_ros.params.table`: the table of every key (physics, plant, trigger,
  logger) and the constants its rows name.
- :mod:`~psmeid_ros.params.physics`: :class:`PlantParams`, the physics and its derived
  quantities.
- :mod:`~psmeid_ros.params.nodes`: the nodes' settings built from the table.
- :mod:`~psmeid_ros.params.sources`: parameter files (rcl's meaning), ``--set``/``-p`` and
  the routing of keys to their nodes.
- :mod:`~psmeid_ros.params.run_config`: :class:`RunConfig`, one run read and validated once.
"""
