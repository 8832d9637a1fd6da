"""Benchmark: the balancing scale of the frequency response by LAPACK gebal
(``scipy.linalg.matrix_balance``) against gebal's sweeps over the non-zeros of A
(``railrig.analysis.numerics.balancing_scale(A, route="sparse")``), and the automatic
frequency response (2 000 frequencies, 0.1–60 Hz) with each, interleaved round by round (in
alternating order, after a warm-up call) so that a change of the machine's load affects both
alike.  Medians of ``--repeat`` rounds; the load average is printed.  The two scales must be
equal (the same sweeps), and so the two responses.

Models: the 1 020-state train (5 coaches of 11 segments), the 1 080-state random model (90
bodies, 400 elements) and the 3 000-state one (250 bodies, 1 111 elements) of
``benchmarks/models.py``.

Run: ``OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/balancing.py [--repeat 3]
[--frf-repeat 1] [--skip-frf]``.
"""

from __future__ import annotations

import argparse
import functools
import os
import time
from unittest import mock

import numpy as np
from models import random_bodies, train_model

import railrig
from railrig.analysis import frequency as fr
from railrig.analysis.frequency import frequency_response
from railrig.analysis.numerics import balancing_scale


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="rounds of the balancing alone")
    ap.add_argument("--frf-repeat", type=int, default=1, help="rounds of the whole response")
    ap.add_argument("--skip-frf", action="store_true", help="time the balancing only")
    args = ap.parse_args()
    f = np.linspace(0.1, 60.0, 2000)
    models = [("train 5x11", lambda: train_model(5, 11)),
              ("random 90/400", lambda: random_bodies(90, 400)),
              ("random 250/1111", lambda: random_bodies(250, 1111))]
    print(f"load average {os.getloadavg()[0]:.1f}; BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'default')}")
    for name, make in models:
        sys_ = railrig.state_space(make())
        A = sys_.A
        times = {"lapack": [], "sparse": [], "auto": []}
        for _ in range(args.repeat):
            for route in times:
                t, s = timed(lambda A=A, route=route: balancing_scale(A, route=route))
                times[route].append(t)
                if route == "lapack":
                    reference = s
                elif not np.array_equal(s, reference):
                    raise SystemExit(f"{name}: the {route} scale differs from gebal's")
        lapack, sparse, auto = (float(np.median(times[r])) for r in times)
        print(f"{name}: {A.shape[0]} states, {np.count_nonzero(A) / A.size:.1%} non-zeros; "
              f"gebal {lapack * 1e3:.1f} ms, sparse sweeps {sparse * 1e3:.1f} ms "
              f"({lapack / sparse:.2f}x), 'auto' {auto * 1e3:.1f} ms; the same scale")
        if args.skip_frf:
            continue
        frf = {"lapack": [], "auto": []}
        results = {}
        frequency_response(sys_, f)                        # warm-up (imports, caches)
        for k in range(args.frf_repeat):
            for route in (list(frf) if k % 2 == 0 else list(frf)[::-1]):
                scale = functools.partial(balancing_scale, route=route)
                with mock.patch.object(fr, "_balancing_scale", scale):
                    t, h = timed(lambda sys_=sys_: frequency_response(sys_, f))
                frf[route].append(t)
                results[route] = h.values
        before, after = (float(np.median(frf[r])) for r in ("lapack", "auto"))
        same = np.array_equal(results["lapack"], results["auto"])
        print(f"  automatic frequency response: with gebal {before:.3f} s, with 'auto' "
              f"{after:.3f} s ({before - after:+.3f} s); responses "
              f"{'identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
