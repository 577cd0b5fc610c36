"""ROS 2 adapters: the plant, trigger and logger nodes, their QoS, and the launcher.

Only the node modules (``plant_node``, ``trigger_node``, ``logger_node``), ``qos``,
``spin``, ``composed`` and ``launch``'s in-process path import rclpy. ``topics`` and
``settings`` are pure (the command line validates node parameters with them before any
node starts).
"""
