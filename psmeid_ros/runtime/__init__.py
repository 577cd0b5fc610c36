"""The nodes' run logic as pure objects (no rclpy): what a node decides, apart from how
its messages travel.

:mod:`~psmeid_ros.runtime.plant` holds the plant's run (start-up handshake, lockstep
slicing, the paced scheduler, episodes, the run report), :mod:`~psmeid_ros.runtime.trigger`
the trigger's (the decider per sample, its answers, the idle timeout, the end of the run),
:mod:`~psmeid_ros.runtime.logger` the logger's inbox and when its bag is closed, and
:mod:`~psmeid_ros.runtime.ending` what they share (exit codes, the acknowledgement wait,
confirmed timeouts). A node in :mod:`psmeid_ros.ros` creates the publishers,
subscriptions, timers and threads, translates messages into calls of its runtime, and
sends what the runtime hands it, as ros2_control's controller manager keeps the read and
the write outside the controllers' update.
"""
