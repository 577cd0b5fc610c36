"""ROS 2 adapters: the plant, trigger and logger nodes, their QoS, and the launcher.

Only the node modules (``plant_node``, ``trigger_node``, ``logger_node``), ``qos``,
``spin``, ``composed`` and ``launch``'s in-process path import rclpy. The nodes'
parameters are :mod:`psmeid_ros.params` (pure: the command line validates a run with them
before any node starts).
"""
