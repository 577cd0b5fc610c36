"""psmeid_ros: simulated boat-hull slams and PSMEID damper triggering on ROS 2.

The pure core (``psmeid_ros.model``, ``psmeid_ros.trigger``, ``psmeid_ros.analysis``)
never imports rclpy; the ROS adapters live in ``psmeid_ros.ros``.
"""

__version__ = "0.1.0"
