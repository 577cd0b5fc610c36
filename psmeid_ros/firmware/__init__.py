"""The C99 trigger firmware (``firmware/``) from Python, without rclpy.

* :mod:`~psmeid_ros.firmware.toolchain` builds the host library and the board images.
* :mod:`~psmeid_ros.firmware.host`: :func:`load_host_core` (the C core on the host, with
  TriggerCore's API; the stable entry point for the trigger node).
* :mod:`~psmeid_ros.firmware.job`: the job image the board application reads, its out table.
* :mod:`~psmeid_ros.firmware.qemu`: runs of the board application under QEMU.
* :mod:`~psmeid_ros.firmware.measure`: exact instruction counts, deadline slack.
* :mod:`~psmeid_ros.firmware.pil`: the board in the loop (UART frames over a socket).
"""

from psmeid_ros.firmware.host import HostTrigger, load_host_core
from psmeid_ros.firmware.toolchain import BOARDS, CORE_NAMES

__all__ = ["BOARDS", "CORE_NAMES", "HostTrigger", "load_host_core"]
