"""The plant's hot paths compiled from C, through ctypes: the steady-state sample map
(``segment.c``, :class:`SegmentKernel`) and the step-by-step path where a contact changes
inside a sample (``contact.c``, :class:`FallbackKernel`: single-step maps and located
contact changes).

:func:`segment_kernel` builds ``libpsmeid_segment.so`` from both files once with the host C
compiler (``cc``, else ``gcc``) into ``$PSMEID_NATIVE_BUILD`` or ``build/native`` of the
source tree (a per-user cache directory when that is not writable), rebuilding when a
source changes, and returns the library, or None with the reason in
:func:`unavailable_reason` when there is no compiler or the build failed. The stepper then
stays on its numpy paths: the same decisions, the same results up to rounding.

Compiled with ``-O3 -march=native -ffp-contract=off``: every row of the product sums its
terms in one fixed order with no fused multiply-add, so the bits do not depend on the
vector width the compiler picks (SSE2 or AVX2 give the same numbers), and the library is
rebuilt for another CPU (its feature flags are part of the file's name).

Pure: no rclpy.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "SOURCE",
    "SOURCES",
    "FallbackKernel",
    "SegmentKernel",
    "build_dir",
    "segment_kernel",
    "unavailable_reason",
]

SOURCE = Path(__file__).resolve().parent / "segment.c"
#: Every C file of the library.
SOURCES = (SOURCE, SOURCE.with_name("contact.c"))
_FLAGS = (
    "-std=c99",
    "-O3",
    "-march=native",
    "-ffp-contract=off",
    "-fno-fast-math",
    "-fPIC",
    "-shared",
)
_WARN = ("-Wall", "-Wextra", "-Werror", "-pedantic")

_P = ctypes.c_void_p
_state: dict[str, object] = {}


def build_dir() -> Path:
    """Where the library goes: $PSMEID_NATIVE_BUILD, else build/native of the source tree,
    else ~/.cache/psmeid_ros/native."""
    env = os.environ.get("PSMEID_NATIVE_BUILD")
    if env:
        return Path(env).resolve()
    tree = Path(__file__).resolve().parents[3] / "build" / "native"
    try:
        tree.mkdir(parents=True, exist_ok=True)
        if os.access(tree, os.W_OK):
            return tree
    except OSError:
        pass
    return Path.home() / ".cache" / "psmeid_ros" / "native"


def _cpu_flags() -> str:
    """The CPU's feature flags (-march=native builds for this CPU: a library built on
    another CPU is not reused)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return line
    except OSError:
        pass
    return os.uname().machine


def _compile(out: Path) -> str | None:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return "no C compiler (cc or gcc) on PATH"
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    proc = subprocess.run(
        [cc, *_FLAGS, *_WARN, "-o", str(tmp), *map(str, SOURCES), "-lm"],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        names = " ".join(p.name for p in SOURCES)
        return f"{cc} failed on {names}: {(proc.stdout + proc.stderr).strip()[-800:]}"
    tmp.replace(out)
    return None


def _library() -> ctypes.CDLL | None:
    if "lib" in _state:
        return _state["lib"]  # type: ignore[return-value]
    lib: ctypes.CDLL | None = None
    reason: str | None = None
    try:
        digest = hashlib.sha256(
            b"".join(p.read_bytes() for p in SOURCES)
            + " ".join(_FLAGS).encode()
            + _cpu_flags().encode()
        ).hexdigest()
        bdir = build_dir()
        bdir.mkdir(parents=True, exist_ok=True)
        out = bdir / f"libpsmeid_segment-{digest[:16]}.so"
        with (bdir / ".build.lock").open("w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # parallel test sessions build once
            if not out.exists():
                reason = _compile(out)
        if reason is None:
            # PyDLL: the calls keep the interpreter (a few µs each; releasing it would let
            # another thread hold it for a whole switch interval before the plant goes on)
            lib = ctypes.PyDLL(str(out))
            fn = lib.psmeid_segment
            fn.restype = ctypes.c_int
            i, d = ctypes.c_int, ctypes.c_double
            fn.argtypes = (i, i, _P, i, i, _P, i, _P, d, i, _P, _P, _P, _P)
            lib.psmeid_segment_max_k.restype = ctypes.c_int
            fb = lib.psmeid_fallback
            fb.restype = ctypes.c_int
            fb.argtypes = (i, i, i, i, i, d, d, d, _P, _P, _P, _P, _P, _P, _P, _P, _P)
            lib.psmeid_fallback_max_k.restype = ctypes.c_int
    except (OSError, subprocess.SubprocessError) as exc:
        lib, reason = None, f"cannot build or load the C sample map: {exc}"
    _state["lib"] = lib
    _state["reason"] = reason
    return lib


def unavailable_reason() -> str | None:
    """Why :func:`segment_kernel` returns None (None when it does not)."""
    _library()
    return _state.get("reason")  # type: ignore[return-value]


def _check_size(k: int, limit: int) -> None:
    if k > limit:
        raise ValueError(f"augmented state of {k} entries: the C kernel takes at most {limit}")


class SegmentKernel:
    """The sample maps of one contact configuration, laid out for ``segment.c``.

    Args:
        Q: the state one sample later, (k, k) on the augmented state.
        gap_rows: signed contact gaps at the start state, (nc, k), m.
        error_rows: the m steps' error-estimate rows, (ne, k), m.
        output_rows: the 7 outputs at the end state, (7, k), SI.
        bound: the certificate's bound rows C (gap > C |y| + margin), (nc, k), m.
        stage_gaps: exact signed gaps of every stage of the sample, (ng, k), m.
        lib: the loaded library.
    """

    def __init__(
        self,
        Q: NDArray[np.float64],
        gap_rows: NDArray[np.float64],
        error_rows: NDArray[np.float64],
        output_rows: NDArray[np.float64],
        bound: NDArray[np.float64],
        stage_gaps: NDArray[np.float64],
        lib: ctypes.CDLL,
    ):
        k = Q.shape[0]
        _check_size(k, lib.psmeid_segment_max_k())
        M = np.vstack([Q, gap_rows, error_rows, output_rows])
        self.k = k
        self.R = M.shape[0]
        self.nc = gap_rows.shape[0]
        self.ne = error_rows.shape[0]
        self._Mt = np.ascontiguousarray(M.T)  # column c of M at Mt[c]
        self._bound = np.ascontiguousarray(bound)
        self._gapsT = np.ascontiguousarray(stage_gaps.T)
        self.ng = stage_gaps.shape[0]
        self._fn = lib.psmeid_segment
        self._args_fixed = (
            self._Mt.ctypes.data,
            self.nc,
            self.ne,
            self._bound.ctypes.data,
            self.ng,
            self._gapsT.ctypes.data,
        )

    def run(
        self,
        y: NDArray[np.float64],
        count: int,
        margin: float,
        states: NDArray[np.float64],
        outs: NDArray[np.float64],
        errs: NDArray[np.float64],
    ) -> int:
        """Integrate up to ``count`` samples from ``y`` (augmented, contiguous float64;
        overwritten with the last state reached) into ``states`` (count, k), ``outs``
        (count, 7) and ``errs`` (count,), stopping at the first sample not certified.

        Returns:
            the number of samples done.
        """
        for a, shape in ((y, (self.k,)), (states, (count, self.k)), (outs, (count, 7))):
            if a.dtype != np.float64 or not a.flags.c_contiguous or a.shape[: len(shape)] != shape:
                raise ValueError(f"buffer of shape {a.shape} {a.dtype}: need {shape} float64")
        if errs.dtype != np.float64 or errs.shape[0] < count:
            raise ValueError(f"errs of shape {errs.shape}: need ({count},) float64")
        return self.run_at(
            y.ctypes.data, count, margin, states.ctypes.data, outs.ctypes.data, errs.ctypes.data
        )

    def run_at(self, y: int, count: int, margin: float, states: int, outs: int, errs: int) -> int:
        """:meth:`run` on buffer addresses the caller keeps alive and sized (the hot path:
        ``ndarray.ctypes`` costs microseconds per call)."""
        Mt, nc, ne, bound, ng, gapsT = self._args_fixed
        n = self._fn(
            self.k, self.R, Mt, nc, ne, bound, ng, gapsT, margin, count, y, states, outs, errs
        )
        if n < 0:
            raise ValueError("the C sample map refused its sizes")
        return int(n)


class FallbackKernel:
    """The step-by-step path of ``contact.c`` for one plant: the maps of its four contact
    configurations, laid out once.

    Args:
        generators: the augmented generators Aa of the configurations (wave, damper) =
            (0,0), (0,1), (1,0), (1,1), each (k, k), 1/s.
        singles: their single-step maps, each (7 nc + 4 + k, k): signed stage gaps (m),
            error-estimate rows (m), the step.
        gap_rows: augmented gap rows, (2, k), m (contact while <= 0).
        displacement: (tip displacement, x, y, z) rows on the state, (4, k - 2).
        g_poly, e_poly: the DP5 step and error polynomials (7 each).
        nc: gaps checked (1: wave only; 2: wave and damper).
        h: step, s.
        lib: the loaded library.
    """

    def __init__(
        self,
        generators: list[NDArray[np.float64]],
        singles: list[NDArray[np.float64]],
        gap_rows: NDArray[np.float64],
        displacement: NDArray[np.float64],
        g_poly: NDArray[np.float64],
        e_poly: NDArray[np.float64],
        nc: int,
        h: float,
        lib: ctypes.CDLL,
    ):
        k = gap_rows.shape[1]
        _check_size(k, lib.psmeid_fallback_max_k())
        rows = 7 * nc + 4 + k
        for S in singles:
            if S.shape != (rows, k):
                raise ValueError(f"single-step map of shape {S.shape}: need {(rows, k)}")
        self.k, self.nc, self.h = k, nc, h
        self._aa = np.ascontiguousarray(np.stack(generators))
        self._single = np.ascontiguousarray(np.stack(singles))
        self._ga = np.ascontiguousarray(gap_rows)
        self._d = np.ascontiguousarray(displacement)
        self._g = np.ascontiguousarray(g_poly, dtype=np.float64)
        self._e = np.ascontiguousarray(e_poly, dtype=np.float64)
        self.y = np.zeros(k)
        self._err = ctypes.c_double()
        self._located = ctypes.c_int()
        self._fn = lib.psmeid_fallback
        self._fixed = (
            self._aa.ctypes.data,
            self._single.ctypes.data,
            self._ga.ctypes.data,
            self._d.ctypes.data,
            self._g.ctypes.data,
            self._e.ctypes.data,
            self.y.ctypes.data,
            ctypes.byref(self._err),
            ctypes.byref(self._located),
        )

    def run(
        self, count: int, n_closed: int, locate: bool, margin: float, rounding: float
    ) -> tuple[int, float, int]:
        """Take up to ``count`` steps from :attr:`y` (the augmented state, overwritten);
        steps ``0 .. n_closed - 1`` with the switch holding.

        Returns:
            (steps done, largest error estimate of those steps (m), how many were
            located); fewer than ``count`` steps: the next one needs the stage-by-stage
            step.
        """
        aa, single, ga, d, g, e, y, err, located = self._fixed
        n = self._fn(
            self.k,
            self.nc,
            count,
            n_closed,
            int(locate),
            self.h,
            margin,
            rounding,
            aa,
            single,
            ga,
            d,
            g,
            e,
            y,
            err,
            located,
        )
        if n < 0:
            raise ValueError("the C step path refused its sizes")
        return int(n), self._err.value, self._located.value


def segment_kernel() -> ctypes.CDLL | None:
    """The loaded library (building it when needed), or None (see unavailable_reason)."""
    return _library()
