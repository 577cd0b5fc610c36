"""The suite's interfaces in one pure layer (no rclpy), below ``bag/``, ``ros/`` and the tools.

- :mod:`~psmeid_ros.interfaces.topics`: the topics, their types and QoS.
- :mod:`~psmeid_ros.interfaces.messages`, :mod:`~psmeid_ros.interfaces.rosargs`,
  :mod:`~psmeid_ros.interfaces.docs`: message fields, ``--ros-args``, the docs' tables.

The parameters are :mod:`psmeid_ros.params`.
"""
