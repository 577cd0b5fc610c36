"""The suite's interfaces in one pure layer (no rclpy), below ``bag/``, ``ros/`` and the tools.

- :mod:`~psmeid_ros.interfaces.spec`: :class:`ParamSpec` and the one validation of a value.
- :mod:`~psmeid_ros.interfaces.topics`: the topics, their types and QoS.
- :mod:`~psmeid_ros.interfaces.nodes`: the node names and each node's parameter table.
- :mod:`~psmeid_ros.interfaces.paramfile`: ROS 2 parameter files read with rcl's meaning.
"""
