"""Benchmark: LAPACK dgeev (eigenvalues and right eigenvectors) on the 996-state random-coupled
model (the random-83 row of benchmarks/families.py, balanced as railrig balances it): the
OpenBLAS build that scipy ships against Intel MKL's, in one process, interleaved rounds.

It measures what bounds the frequency response of that row: python-control's time divided by
one dgeev is the largest ratio any route with a complete eigendecomposition can reach there
(docs/performance.md).  MKL is not a railrig dependency; this script looks for its runtime
library ``libmkl_rt.so.*`` in the ``lib`` folder of the running Python's prefix (where ``pip
install mkl`` puts it) or at ``--mkl PATH``, and calls ``LAPACKE_dgeev`` through ctypes on a
copy of the same matrix.  MKL's threads follow ``MKL_NUM_THREADS`` and
``MKL_THREADING_LAYER`` (``SEQUENTIAL``, or ``GNU`` for two threads with the GNU OpenMP
runtime).  Without MKL only the OpenBLAS figure is printed.

Run: ``OMP_NUM_THREADS=1 MKL_THREADING_LAYER=SEQUENTIAL .venv/bin/python benchmarks/lapack.py``
(after ``.venv/bin/python -m pip install mkl``; 229 MB, x86-64 only).
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import os
import sys
import time

import numpy as np
import scipy.linalg as sla
from models import random_bodies

import railrig
from railrig.analysis.numerics import balanced


def find_mkl(path: str | None) -> str | None:
    """The MKL runtime library: ``path``, or the newest ``libmkl_rt.so.*`` under the prefix."""
    if path:
        return path
    found = sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*")))
    return found[-1] if found else None


def mkl_geev(lib: ctypes.CDLL, A: np.ndarray):
    """Eigenvalues of ``A`` by MKL's LAPACKE_dgeev (right vectors computed, as railrig's)."""
    n = A.shape[0]
    P = ctypes.POINTER(ctypes.c_double)
    fn = lib.LAPACKE_dgeev
    fn.restype = ctypes.c_int
    fn.argtypes = [ctypes.c_int, ctypes.c_char, ctypes.c_char, ctypes.c_int, P, ctypes.c_int,
                   P, P, P, ctypes.c_int, P, ctypes.c_int]
    a = np.asfortranarray(A.copy())
    wr, wi, vl = np.empty(n), np.empty(n), np.empty(1)
    vr = np.empty((n, n), order="F")
    info = fn(102, b"N", b"V", n, a.ctypes.data_as(P), n, wr.ctypes.data_as(P),
              wi.ctypes.data_as(P), vl.ctypes.data_as(P), 1, vr.ctypes.data_as(P), n)
    if info != 0:
        raise RuntimeError(f"LAPACKE_dgeev returned {info}")
    return wr + 1j * wi


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=83)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--mkl", default=None, help="path of libmkl_rt.so (default: the prefix's)")
    args = ap.parse_args()
    sys_ = railrig.state_space(random_bodies(args.bodies, int(round(400 * args.bodies / 90))))
    A = balanced(sys_).A
    n = A.shape[0]
    geev, geev_lwork = sla.get_lapack_funcs(("geev", "geev_lwork"), (A,))
    work, _ = geev_lwork(n, compute_vl=0, compute_vr=1)

    def openblas():
        wr, wi, _, _, info = geev(A, compute_vl=0, compute_vr=1, lwork=int(work))
        return wr + 1j * wi

    runs = {"OpenBLAS (scipy)": openblas}
    path = find_mkl(args.mkl)
    if path:
        lib = ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
        runs["MKL"] = lambda: mkl_geev(lib, A)
    print(f"{sys_.name}: {n} states; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}, "
          f"MKL_NUM_THREADS={os.environ.get('MKL_NUM_THREADS')}, "
          f"MKL_THREADING_LAYER={os.environ.get('MKL_THREADING_LAYER')}; MKL: {path or 'none'}; "
          f"load average {os.getloadavg()[0]:.1f}")
    values = {name: np.sort_complex(fn()) for name, fn in runs.items()}
    if "MKL" in values:
        ref = values["OpenBLAS (scipy)"]
        print(f"  eigenvalues agree to {np.abs(values['MKL'] - ref).max() / np.abs(ref).max():.1e}"
              " (relative to the largest)")
    times = {name: [] for name in runs}
    for _ in range(args.rounds):
        for name, fn in runs.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    for name, v in times.items():
        print(f"  {name:18s} median {np.median(v) * 1e3:6.0f} ms  (range {min(v) * 1e3:.0f}–"
              f"{max(v) * 1e3:.0f} ms, {args.rounds} rounds)")
    if "MKL" in times:
        ratio = np.median(times["OpenBLAS (scipy)"]) / np.median(times["MKL"])
        print(f"  OpenBLAS / MKL: {ratio:.2f}")


if __name__ == "__main__":
    main()
