"""A :class:`~psmeid_ros.bag.writer.BagWriter` in a process of its own.

In one process (``psmeid run --in-process``) the logger shares an interpreter, and so a
lock, with the plant's pacing thread; the bag's writes and the per-sample copies of every
batch (``unbatch``) take about 2 us of every 10 us sample at 100 kHz (the writer
process's copies and bag run at about 520,000 samples/s, docs/performance.md), and
every one of them holds off the pacing thread's next deadline. :class:`WriterProcess`
keeps the logger's side to one pipe write per poll: a child interpreter (no rclpy, normal
scheduling, so it runs on the core the pacing thread leaves) unpacks, copies and writes,
as rosbag2's recorder hands its messages to a writer thread.

Protocol, over two pipes with :class:`multiprocessing.connection.Connection` framing (a
pickled tuple per message):

- parent → child: ``("open", kwargs)`` once, then ``("topic", name, msgtype, qos)``,
  ``("write", name, messages, stamps)``, ``("batches", name, messages, stamps,
  unbatch_topic)``, ``("mark", key, value)``, ``("flush",)`` and ``("close",)``;
- child → parent: ``("ready", mcap_path)`` or ``("error", text)`` to ``open``, at most
  one ``("error", text)`` while writing (then nothing more is written; the bag is sealed
  with what reached the disk when it closes), and ``("closed", topics)`` or
  ``("failed", text)`` to ``close``.

The child ignores SIGINT and SIGTERM (the logger decides when the bag closes) and closes
the bag when the pipe ends without a ``close``: a logger killed with SIGKILL still leaves
a readable bag with everything it had handed over. A child that ends without closing the
bag (killed by a signal) leaves it unfinished; :meth:`WriterProcess.close` then seals it
in place (:func:`~psmeid_ros.bag.seal.seal_bag`): a closed bag of what the child had
written.

Pure Python, no rclpy.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from psmeid_ros.bag.layout import CHUNK_SIZE
from psmeid_ros.errors import BagError

__all__ = ["WriterProcess"]

#: How long :meth:`WriterProcess.close` waits for the child to write its backlog, s.
CLOSE_TIMEOUT_S = 60.0
#: How long the child may take to open the bag, s (an interpreter start and imports).
OPEN_TIMEOUT_S = 60.0
#: How long a child whose pipe has ended is given to report its exit status, s.
GONE_WAIT_S = 1.0
#: The pipes' capacity, bytes (Linux F_SETPIPE_SZ; the default 64 KiB is 2 polls at N=20).
PIPE_BYTES = 1 << 20


def _grow(fd: int) -> None:
    # not Linux, or over /proc/sys/fs/pipe-max-size: the default capacity
    with contextlib.suppress(ImportError, OSError):
        import fcntl

        fcntl.fcntl(fd, 1031, PIPE_BYTES)  # F_SETPIPE_SZ


class WriterProcess:
    """The parts of :class:`~psmeid_ros.bag.writer.BagWriter` the logger uses, with the
    writing done in a child process.

    Writes return once their data is in the pipe; an error of the child (a full disk, an
    invalid log time) is raised as :class:`BagError` by the next call after it arrived,
    or by :meth:`close`. Counts (:attr:`topics`, :attr:`message_count`) are of the
    messages handed over.

    Args:
        path, chunk_size, overwrite, custom_data: as :class:`BagWriter`'s.

    Raises:
        BagError: as :class:`BagWriter` (the bag exists, cannot be created), or the child
            could not be started.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = CHUNK_SIZE,
        overwrite: bool = False,
        custom_data: dict[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        self._topics: dict[str, int] = {}
        self._count = 0
        self._closed = False
        self._error: str | None = None
        cmd_r, cmd_w = os.pipe()
        rep_r, rep_w = os.pipe()
        _grow(cmd_w)
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "psmeid_ros.bag.writer_process", str(cmd_r), str(rep_w)],
                pass_fds=(cmd_r, rep_w),
                stdin=subprocess.DEVNULL,
                close_fds=True,
            )
        except OSError as exc:
            for fd in (cmd_r, cmd_w, rep_r, rep_w):
                os.close(fd)
            raise BagError(f"cannot start the bag writer process: {exc.strerror}") from None
        os.close(cmd_r)
        os.close(rep_w)
        self._cmd = Connection(cmd_w, readable=False)
        self._rep = Connection(rep_r, writable=False)
        self._send(
            (
                "open",
                {
                    "path": str(self.path),
                    "chunk_size": chunk_size,
                    "overwrite": overwrite,
                    "custom_data": dict(custom_data or {}),
                },
            )
        )
        reply = self._reply(OPEN_TIMEOUT_S)
        if reply[0] != "ready":
            self._reap()
            raise BagError(reply[1])
        self.mcap_path = Path(reply[1])

    # ----------------------------------------------------------------- plumbing
    def _send(self, msg: tuple[Any, ...]) -> None:
        try:
            self._cmd.send(msg)
        except (BrokenPipeError, OSError):
            raise BagError(self._gone()) from None

    def _reply(self, timeout: float) -> tuple[Any, ...]:
        try:
            if self._rep.poll(timeout):
                got: tuple[Any, ...] = self._rep.recv()
                return got
        except (EOFError, OSError):
            pass
        return ("gone", self._gone())

    def _gone(self) -> str:
        try:  # its pipe ends as it dies: the exit status follows once its threads end
            code: int | None = self._proc.wait(GONE_WAIT_S)
        except subprocess.TimeoutExpired:
            code = None
        if code is None:
            how = "is not answering"
        elif code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
        else:
            how = f"ended with status {code}"
        return f"the bag writer process (pid {self._proc.pid}) of '{self.path}' {how}"

    def _check(self) -> None:
        """Raise the child's error, if one has arrived (without waiting)."""
        if self._error is None:
            try:
                if self._rep.poll():
                    self._error = str(self._rep.recv()[1])
            except (EOFError, OSError):
                self._error = self._gone()
        if self._error is None and self._proc.poll() is not None:
            # the end of its pipe can show some milliseconds after the child has died
            self._error = self._gone()
        if self._error is not None:
            raise BagError(self._error)
        if self._closed:
            raise BagError(f"bag '{self.path}' is closed")

    def _reap(self) -> None:
        for conn in (self._cmd, self._rep):
            conn.close()
        try:
            self._proc.wait(CLOSE_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()

    # ----------------------------------------------------------------- the writer's face
    @property
    def pid(self) -> int:
        """The child's process id."""
        return self._proc.pid

    @property
    def returncode(self) -> int | None:
        """The child's exit status once it has ended (after :meth:`close`), else None."""
        return self._proc.returncode

    @property
    def topics(self) -> dict[str, int]:
        """Topic name -> messages handed over so far."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Messages handed over so far."""
        return self._count

    def has_topic(self, topic: str) -> bool:
        """Whether ``topic`` has a channel already."""
        return topic in self._topics

    def add_topic(
        self, topic: str, msgtype: str, *, offered_qos_profiles: Sequence[Any] = ()
    ) -> None:
        """Register a channel (:meth:`BagWriter.add_topic`)."""
        self._check()
        if topic in self._topics:
            raise BagError(f"topic '{topic}' is already registered in bag '{self.path}'")
        self._send(("topic", topic, msgtype, list(offered_qos_profiles)))
        self._topics[topic] = 0

    def _count_in(self, topic: str, n: int) -> None:
        if topic not in self._topics:
            raise BagError(f"topic '{topic}' is not registered in bag '{self.path}'")
        self._topics[topic] += n
        self._count += n

    def write_batch(
        self, topic: str, messages: Sequence[bytes], log_times_ns: Sequence[int]
    ) -> None:
        """Hand serialized messages of one topic over (:meth:`BagWriter.write_batch`)."""
        self._check()
        if len(messages) != len(log_times_ns):
            raise BagError(
                f"{len(messages)} message(s) but {len(log_times_ns)} log time(s) for '{topic}'"
            )
        self._count_in(topic, len(messages))
        self._send(("write", topic, list(messages), list(log_times_ns)))

    def write_plant_batches(
        self,
        topic: str,
        messages: Sequence[bytes],
        log_times_ns: Sequence[int],
        unbatch_topic: str | None,
        samples: int,
    ) -> None:
        """Hand ``PlantSampleBatch`` messages over; the child also writes each one's
        samples as ``PlantSample`` on ``unbatch_topic`` (when given, registered).

        Args:
            samples: how many samples the messages carry (for the counts).
        """
        self._check()
        self._count_in(topic, len(messages))
        if unbatch_topic is not None:
            self._count_in(unbatch_topic, samples)
        self._send(("batches", topic, list(messages), list(log_times_ns), unbatch_topic))

    def mark(self, key: str, value: str) -> None:
        """Add a custom_data entry while recording (:meth:`BagWriter.mark`); also after
        an error of the child (the mark does not depend on the writes).

        Raises:
            BagError: closed, or the child is gone.
        """
        if self._closed:
            raise BagError(f"bag '{self.path}' is closed")
        self._send(("mark", str(key), str(value)))

    def flush(self) -> None:
        """Close the open chunk (asynchronously)."""
        self._check()
        self._send(("flush",))

    def close(self) -> None:
        """Write what was handed over, close the bag and end the child (idempotent).

        Raises:
            BagError: the child's error (the bag is closed as far as it could be).
        """
        if self._closed:
            return
        self._closed = True
        error = self._error
        answered = False
        try:
            self._cmd.send(("close",))
        except (BrokenPipeError, OSError):
            error = error or self._gone()
        else:
            while True:
                reply = self._reply(CLOSE_TIMEOUT_S)
                if reply[0] == "error":  # a write failed (the child goes on to close)
                    error = error or str(reply[1])
                    continue
                answered = reply[0] != "gone"
                if reply[0] != "closed":
                    error = str(reply[1]) if answered else error or str(reply[1])
                break
        self._reap()
        if not answered:  # the child never closed the bag: seal it here
            from psmeid_ros.bag.seal import seal_bag

            try:
                report = seal_bag(self.path)
                error = (
                    f"{error}; the bag is closed with the {report.scan.message_count} "
                    "message(s) it had written"
                )
            except BagError as exc:
                error = f"{error}; {exc}"
        if error is not None:
            raise BagError(error)


# --------------------------------------------------------------------- the child
def _serve(cmd: Connection, rep: Connection) -> int:
    from psmeid_ros.bag.cdr import unbatch_plant_batch, unpack_plant_batch
    from psmeid_ros.bag.writer import BagWriter

    kind, kwargs = cmd.recv()
    assert kind == "open"
    try:
        writer = BagWriter(**kwargs)
    except BagError as exc:
        rep.send(("error", str(exc)))
        return 0
    rep.send(("ready", str(writer.mcap_path)))
    failed = False
    answer: Connection | None = rep
    while True:
        try:
            msg = cmd.recv()
        except (EOFError, OSError):
            msg = ("close",)  # the logger is gone: what it handed over is kept
            answer = None
        if msg[0] == "close":
            break
        if msg[0] == "mark":
            writer.mark(msg[1], msg[2])
            continue
        if failed:
            continue
        try:
            if msg[0] == "write":
                writer.write_batch(msg[1], msg[2], msg[3])
            elif msg[0] == "batches":
                _, topic, messages, stamps, unbatch_topic = msg
                writer.write_batch(topic, messages, stamps)
                if unbatch_topic is not None:
                    for data in messages:
                        copies, ts = unbatch_plant_batch(unpack_plant_batch(data))
                        writer.write_batch(unbatch_topic, copies, ts)
            elif msg[0] == "topic":
                writer.add_topic(msg[1], msg[2], offered_qos_profiles=msg[3])
            elif msg[0] == "flush":
                writer.flush()
        except BagError as exc:
            failed = True
            rep.send(("error", str(exc)))
    try:
        writer.close()
    except BagError as exc:
        if answer is not None:
            answer.send(("failed", str(exc)))
        return 1
    if answer is not None:
        answer.send(("closed", writer.topics))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """The child: ``python -m psmeid_ros.bag.writer_process CMD_FD REPLY_FD``."""
    args = list(sys.argv[1:] if argv is None else argv)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    # off the parent's SCHED_FIFO (the writer runs where the real-time threads leave
    # room) and off its CPU pinning (cpu_affinity): any CPU will do
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setaffinity(0, range(os.cpu_count() or 1))
    cmd = Connection(int(args[0]), writable=False)
    rep = Connection(int(args[1]), readable=False)
    return _serve(cmd, rep)


if __name__ == "__main__":
    sys.exit(main())
