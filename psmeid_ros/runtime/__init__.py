"""The nodes' run logic as pure objects (no rclpy): what a node decides, apart from how
its messages travel.

:mod:`~psmeid_ros.runtime.plant` holds the plant's run, one module per role
(:mod:`~psmeid_ros.runtime.plant_core` its state, messages, episodes and ending,
:mod:`~psmeid_ros.runtime.startup` the start-up handshake,
:mod:`~psmeid_ros.runtime.lockstep` lockstep slicing, :mod:`~psmeid_ros.runtime.release`
the trigger's answers and release vetting, :mod:`~psmeid_ros.runtime.causal` the causal
gate, :mod:`~psmeid_ros.runtime.paced` the paced scheduler,
:mod:`~psmeid_ros.runtime.clock` its time source), :mod:`~psmeid_ros.runtime.trigger`
the trigger's (the decider per sample, its answers, the idle timeout, the end of the run),
:mod:`~psmeid_ros.runtime.logger` the logger's inbox and when its bag is closed, and
:mod:`~psmeid_ros.runtime.ending` what they share (exit codes, the acknowledgement wait,
confirmed timeouts). A node in :mod:`psmeid_ros.ros` creates the publishers,
subscriptions, timers and threads, translates messages into calls of its runtime, and
sends what the runtime hands it, as ros2_control's controller manager keeps the read and
the write outside the controllers' update.
"""
