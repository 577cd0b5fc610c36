"""The nodes' run logic as pure objects (no rclpy): what a node decides, apart from how
its messages travel.

:mod:`~psmeid_ros.runtime.plant` holds the plant's run (start-up handshake, lockstep
slicing, the paced scheduler, episodes, the run report) and
:mod:`~psmeid_ros.runtime.ending` what the nodes share (exit codes, the acknowledgement
wait, confirmed timeouts). A node in :mod:`psmeid_ros.ros` creates the publishers,
subscriptions, timers and threads, translates messages into calls of its runtime, and
sends what the runtime hands it, as ros2_control's controller manager keeps the read and
the write outside the controllers' update.
"""
