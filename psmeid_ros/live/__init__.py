"""The live view in Foxglove (``--foxglove``): a pure core (:mod:`psmeid_ros.live.core`)
and the WebSocket server around it (:mod:`psmeid_ros.live.server`); neither imports
rclpy."""
