"""Pure bag code (no rclpy): rosbag2-compatible MCAP bags of the suite's topics.

- :mod:`~psmeid_ros.bag.types`: the rosbags typestore with ``psmeid_msgs`` registered,
  ``ros2msg`` schema text and RIHS01 hashes.
- :mod:`~psmeid_ros.bag.writer`: :class:`BagWriter`, a bag directory (``metadata.yaml``
  version 9 + ``<name>_0.mcap``, profile ``ros2``) written with Foxglove's MCAP writer
  (``foxglove-sdk``): chunk CRCs, bounded chunks that reach the OS as they close,
  channels carrying the offered QoS.
- :mod:`~psmeid_ros.bag.layout`: the file layout (file name, profile, chunk size), finding
  a bag's ``.mcap``, reading and checking its ``metadata.yaml`` and its run's custom_data
  (one place for writer, reader, replay and repair).
- :mod:`~psmeid_ros.bag.scan`: the scanner every read goes through: :func:`scan_mcap`
  says what an ``.mcap`` holds and what is damaged, record by record; :func:`check_mcap`
  refuses anything but an intact, closed file.
- :mod:`~psmeid_ros.bag.reader`: :func:`read_run` opens a bag dir or a plain ``.mcap`` and
  returns the plant samples as numpy arrays named like ``SimResult``'s; :func:`verify_crcs`
  checks every chunk CRC with the ``mcap`` reader.
- :mod:`~psmeid_ros.bag.repair`: the rewriter: :func:`repair_bag` writes a clean bag from
  what the scan found intact.
- :mod:`~psmeid_ros.bag.seal`: :func:`seal_bag` closes in place the bag of a writer that
  stopped (its process killed, the disk full), without a copy.
"""

from psmeid_ros.bag.layout import find_mcap, locate_bag, mcap_file
from psmeid_ros.bag.reader import BagRun, ReleaseRecord, read_run, verify_crcs
from psmeid_ros.bag.writer import BagWriter, make_qos

# the scanner and the rewriter are imported from their modules (they load the mcap
# library, which the node processes importing psmeid_ros.bag.cdr do not need)
__all__ = [
    "BagRun",
    "BagWriter",
    "ReleaseRecord",
    "find_mcap",
    "locate_bag",
    "make_qos",
    "mcap_file",
    "read_run",
    "verify_crcs",
]
