"""Benchmark-only references and machine set-up for the time-response comparisons.

``extended_precision_foh``
    The exact first-order-hold recursion in extended precision, independent of railrig's
    modal route and of the peers (defined and described in ``tests/oracles.py``, the same
    oracle as the tests use).
``extended_precision_response``
    ``C (sI − A)⁻¹ B`` at one frequency by Gaussian elimination in extended precision (also
    from ``tests/oracles.py``).
``keep_freed_memory``
    glibc's malloc without ``mmap`` for large blocks and without trimming of the heap
    (``MALLOC_MMAP_MAX_=0``, ``MALLOC_TRIM_THRESHOLD_``), so memory a call frees stays with
    the process and the next call's record reuses resident pages.  On
    the shared virtual machine free memory is handed back to the host within seconds (free
    page reporting) and its next first touch costs kernel and host time — several seconds
    per gigabyte, varying with what ran before (``benchmarks/peer_cost.py`` measures it) —
    which would be charged to whichever call allocates next.
``Clock``
    Wall time and CPU time (user, system, and their sum over all threads of this process,
    from ``getrusage``) of a block.
"""

from __future__ import annotations

import ctypes.util
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from oracles import (  # noqa: E402,F401  (re-exported for the benchmarks)
    extended_precision_foh,
    extended_precision_response,
)


class Clock:
    """Wall time and CPU time (user + system, all threads of this process) of a block."""

    def __enter__(self):
        self.r0, self.t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        return self

    def __exit__(self, *exc):
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        self.wall = time.perf_counter() - self.t0
        self.user = r1.ru_utime - self.r0.ru_utime
        self.system = r1.ru_stime - self.r0.ru_stime
        self.cpu = self.user + self.system

    def __str__(self):
        return f"wall {self.wall:6.2f} s, user {self.user:6.2f} s, system {self.system:5.2f} s"


def relative_error(Y: np.ndarray, ref: np.ndarray) -> float:
    """Largest |Y − ref| per output relative to that output's peak in ``ref``, over the
    outputs whose peak is above 1e-12 of the largest (the others are not excited: rounding
    only)."""
    peak = np.abs(ref).max(axis=0)
    live = peak > 1e-12 * peak.max()
    return float(np.max(np.abs(Y[:, live] - ref[:, live]) / peak[live]))


def keep_freed_memory() -> bool:
    """Make glibc keep freed memory in the process (see the module): no ``mmap`` for large
    blocks and a trim threshold of 10¹² bytes, set through the environment variables
    ``MALLOC_MMAP_MAX_`` and ``MALLOC_TRIM_THRESHOLD_`` (sizes beyond 2³¹ − 1, which
    ``mallopt`` cannot take), by starting the script once more with them when they are not
    set.  Returns whether they are in effect (False on systems without glibc)."""
    if not ctypes.util.find_library("c") or not sys.platform.startswith("linux"):
        return False
    want = {"MALLOC_MMAP_MAX_": "0", "MALLOC_TRIM_THRESHOLD_": str(10 ** 12)}
    if all(os.environ.get(k) == v for k, v in want.items()):
        return True
    if os.environ.get("RAILRIG_BENCH_REEXEC"):
        return False                     # set once already and still not in effect
    os.execve(sys.executable, [sys.executable, *sys.argv],
              {**os.environ, **want, "RAILRIG_BENCH_REEXEC": "1"})
    return False  # pragma: no cover - execve does not return


def touch(nbytes: int) -> None:
    """Allocate, write and free ``nbytes`` (with :func:`keep_freed_memory` the pages stay
    resident for the next allocation)."""
    x = np.empty(max(1, int(nbytes) // 8))
    x.fill(1.0)
    del x
