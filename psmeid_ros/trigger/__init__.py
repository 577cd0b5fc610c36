"""Pure trigger logic (no ROS import): the embedded-style state machine."""

from psmeid_ros.trigger.core import TriggerCore, TriggerParams

__all__ = ["TriggerCore", "TriggerParams"]
