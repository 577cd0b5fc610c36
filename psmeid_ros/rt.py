"""Real-time hygiene for a node's process, as ros2_control's ``ros2_control_node`` offers it
(pure: no rclpy): CPU affinity, a SCHED_FIFO priority, locked memory, and a 1 us timer slack.

Each option is tried when asked for and answered by one line: what was done, or why the
OS refused and what would allow it (rtprio / memlock limits, CAP_SYS_NICE / CAP_IPC_LOCK in
a container). A refusal is not an error: the node runs on without it and says so.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
from collections.abc import Sequence
from pathlib import Path

__all__ = ["apply_realtime", "pacing_summary", "set_timer_slack"]

_MCL_CURRENT, _MCL_FUTURE = 1, 2
_PR_SET_TIMERSLACK = 29


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def set_timer_slack(ns: int = 1000) -> str | None:
    """Timer slack of the calling thread, ns (Linux default 50 us: a sleep ends up to that
    late). Returns None when set, else the reason."""
    try:
        if _libc().prctl(_PR_SET_TIMERSLACK, ns, 0, 0, 0) != 0:
            return os.strerror(ctypes.get_errno())
    except (OSError, AttributeError) as exc:
        return str(exc)
    return None


def _threads() -> list[int]:
    """Thread ids of this process (Linux; the calling thread first)."""
    own = [threading.get_native_id()]
    try:
        return own + sorted(
            int(t.name) for t in Path("/proc/self/task").iterdir() if int(t.name) != own[0]
        )
    except OSError:
        return own


def apply_realtime(
    cpu_affinity: Sequence[int] | int = (), thread_priority: int = 0, lock_memory: bool = False
) -> list[str]:
    """Apply the options asked for to every thread of the calling process (the
    middleware's receive threads too: a message waits for them) and, by inheritance, to
    the threads it starts later.

    Returns:
        one line per option asked for (nothing for options left at their defaults).
    """
    lines: list[str] = []
    if isinstance(cpu_affinity, int):
        cpu_affinity = () if cpu_affinity < 0 else (cpu_affinity,)
    if cpu_affinity:
        try:
            for tid in _threads():
                os.sched_setaffinity(tid, set(cpu_affinity))
            got = sorted(os.sched_getaffinity(0))
            lines.append(f"cpu_affinity: pinned to CPU(s) {', '.join(map(str, got))}")
        except OSError as exc:
            lines.append(
                f"cpu_affinity: the OS refused CPU(s) {list(cpu_affinity)} ({exc.strerror}); "
                f"running on CPU(s) {sorted(os.sched_getaffinity(0))}"
            )
    if thread_priority:
        try:
            tids = _threads()
            for tid in tids:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(thread_priority))
            lines.append(
                f"thread_priority: SCHED_FIFO priority {thread_priority} ({len(tids)} threads)"
            )
        except OSError as exc:
            lines.append(
                f"thread_priority: the OS refused SCHED_FIFO priority {thread_priority} "
                f"({exc.strerror}); running with normal scheduling (needs an rtprio limit "
                ">= the priority, `ulimit -r`, or CAP_SYS_NICE)"
            )
    if lock_memory:
        try:
            libc = _libc()
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
                raise OSError(ctypes.get_errno(), os.strerror(ctypes.get_errno()))
            lines.append("lock_memory: all current and future pages locked (mlockall)")
        except OSError as exc:
            lines.append(
                f"lock_memory: the OS refused mlockall ({exc.strerror}); memory not locked "
                "(needs a memlock limit of unlimited, `ulimit -l`, or CAP_IPC_LOCK)"
            )
    return lines


def pacing_summary(
    compute: Sequence[float], publish: Sequence[float], wall: float | None
) -> dict[str, float] | None:
    """Where a paced loop's time goes, µs per message: the integration of each message
    (``compute``, s), its publish (``publish``, s; in one process with the bus readers'
    work), their sum, and the share of the run's wall time (``wall``, s) the two took
    (``busy_share``: near 1 the loop no longer waits for any deadline). A message stopped
    between its integration and its publish is left out. None without messages."""
    import numpy as np

    n = min(len(compute), len(publish))
    if n == 0:
        return None
    c, p = np.asarray(compute[:n]), np.asarray(publish[:n])
    both = c + p
    return {
        "compute_mean": float(c.mean()) * 1e6,
        "compute_p99": float(np.percentile(c, 99)) * 1e6,
        "publish_mean": float(p.mean()) * 1e6,
        "publish_p99": float(np.percentile(p, 99)) * 1e6,
        "busy_mean": float(both.mean()) * 1e6,
        "busy_p99": float(np.percentile(both, 99)) * 1e6,
        "busy_share": float(both.sum() / wall) if wall else 0.0,
    }
