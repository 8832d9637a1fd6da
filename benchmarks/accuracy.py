"""Accuracy sweep: the automatic frequency response on model variants no test was tuned on,
against dense LU solves.

Cases (all new draws; none is a benchmark family or a test model):

* random-coupled bodies (benchmarks/models.py ``random_bodies``), 4–20 bodies, seeds
  ``--seed`` … ``--seed + --cases − 1``, in six variants taken in turn: as the family; damping
  ×0.01 (ζ down to about 1e-4); damping ×20 (overdamped modes); coupling stiffnesses
  10⁴–10⁹ N/m; free-floating (no ground bushings: rigid-body modes and mechanisms); masses
  1–5 000 kg with damping ×0.1.  Outputs alternate acceleration, displacement, velocity.
* every library model with inputs and outputs, twice, each positive float parameter scaled by
  a factor drawn from 0.6–1.6.

Each case runs on two grids, 2 000 frequencies 0.1–60 Hz (linear) and 1 500 frequencies
0.01–300 Hz (logarithmic).  The error is the largest over the grid of ``|H − H_ref|``
relative to the output's largest ``|H_ref|`` (the measure of the 1e-9 goal of
docs/performance.md), with ``H_ref`` one dense LU solve per frequency.  Where it exceeds
1e-10, the line adds the reference's own uncertainty there: the difference between the
dense solve and the same solve after one step of iterative refinement, and python-control
+ slycot's result against the refined solve.  A railrig error of the size of those is the
conditioning of the problem, not of the route.  Where it exceeds 5e-10, the line after it
gives the three errors against a solve in extended precision (Gaussian elimination in
``numpy.clongdouble``, benchmarks/reference.py; within 3e-17 of 40-digit arithmetic next to the
coach's nearly undamped 1.05 Hz mode) at the frequency of railrig's largest error against the
refined solve, all input columns.

``--time`` checks ``simulate`` on the same cases instead: 4 000 steps of 1 ms, a sine of
random frequency (0.5–20 Hz) and phase on every input, against the exact first-order-hold
recursion in extended precision (benchmarks/reference.py), per output relative to its peak
(outputs with a rate feed-through ``D1`` left out: the reference has none).  An unstable case
(a :class:`~railrig.analysis.timeresp.GrowthWarning`) is listed with its warning and left out
of the largest error: its relative accuracy is not defined by the method alone.

Run: ``.venv/bin/python benchmarks/accuracy.py [--cases 24] [--seed 1000] [--time]`` (about 4
minutes for the defaults, one BLAS thread).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import control
import numpy as np
from models import dense, random_bodies, row_error
from reference import extended_precision_foh, extended_precision_response

import railrig
from railrig import library
from railrig.analysis.frequency import frequency_response
from railrig.analysis.timeresp import GrowthWarning, simulate

#: the six variants of the random-coupled bodies, taken in turn
VARIANTS = [("family", {}),
            ("damping x0.01", {"damping_scale": 0.01}),
            ("damping x20", {"damping_scale": 20.0}),
            ("stiffness 1e4-1e9", {"stiffness_exponents": (4.0, 9.0)}),
            ("free-floating", {"grounded": False}),
            ("masses 1-5000 kg", {"mass_range": (1.0, 5000.0), "damping_scale": 0.1})]
GRIDS = {"lin 0.1-60 Hz": np.linspace(0.1, 60.0, 2000),
         "log 0.01-300 Hz": np.logspace(-2.0, np.log10(300.0), 1500)}
#: errors above this get the reference's own uncertainty printed beside them
EXPLAIN_ABOVE = 1e-10
#: and above this an extended-precision solve at the worst frequency
EXACT_ABOVE = 5e-10


def cases(n_cases: int, seed: int):
    """(label, builder) of every case."""
    out = []
    for k in range(n_cases):
        rng = np.random.default_rng(seed + k)
        nb = int(rng.integers(4, 21))
        name, kw = VARIANTS[k % len(VARIANTS)]
        out.append((f"bodies {seed + k} ({name})",
                    lambda rng=rng, nb=nb, kw=kw: random_bodies(
                        nb, int(round(4.4 * nb)), min(4, nb), min(6, nb), rng=rng,
                        output_kinds=("acceleration", "displacement", "velocity"), **kw)))
    rng = np.random.default_rng(seed)
    for name in library.names():
        for rep in range(2):
            params = {p: v * float(rng.uniform(0.6, 1.6))
                      for p, v in library.defaults(name).items()
                      if isinstance(v, float) and v > 0}
            out.append((f"{name} varied {rep + 1}",
                        lambda name=name, params=params: library.build(name, **params)))
    return out


def peer(sys_, f):
    """python-control + slycot's response (with the ``s D1`` term), (output, input, f)."""
    h = control.ss(sys_.A, sys_.B, sys_.C, sys_.D).frequency_response(2 * np.pi * f).complex
    h = np.asarray(h).reshape(len(sys_.outputs), len(sys_.inputs), len(f))
    return h + (2j * np.pi * f)[None, None, :] * sys_.D1[:, :, None]


def exact_errors(sys_, f, results, ref2):
    """The errors of each of ``results`` (name → (output, input, f) array) against the
    extended-precision solve at the frequency of the first one's largest error against
    ``ref2``, relative to each output's largest ``|ref2|``: ``(frequency, errors)``."""
    scale = np.abs(ref2).max(axis=(1, 2))
    first = next(iter(results.values()))
    k = int(np.unravel_index(np.argmax(np.abs(first - ref2) / scale[:, None, None]),
                             first.shape)[2])
    s = 2j * np.pi * f[k]
    y = extended_precision_response(sys_.A, sys_.B, sys_.C, s) + sys_.D + s * sys_.D1
    return f[k], {name: float(np.max(np.abs(h[:, :, k] - y) / scale[:, None]))
                  for name, h in results.items()}


def time_sweep(all_cases, seed: int, steps: int = 4000, h: float = 1e-3) -> None:
    """``simulate`` on every case against the extended-precision recursion (see --time)."""
    print(f"{'case':44s} {'states':>6s} {'err':>8s}   (per output relative to its peak)")
    worst, n_runs, t0 = 0.0, 0, time.perf_counter()
    t = h * np.arange(steps)
    for label, build in all_cases:
        sys_ = railrig.state_space(build())
        seen = ~np.any(sys_.D1 != 0, axis=1)
        if not sys_.inputs or not seen.any():
            continue
        rng = np.random.default_rng(seed + n_runs)
        m = len(sys_.inputs)
        U = np.sin(2 * np.pi * rng.uniform(0.5, 20.0, m)[None, :] * t[:, None]
                   + rng.uniform(0.0, 2 * np.pi, m)[None, :])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", GrowthWarning)
            res = simulate(sys_, t, {name: U[:, j] for j, name in enumerate(sys_.inputs)})
        got = np.column_stack([res[o] for o in sys_.outputs])
        ref = extended_precision_foh(sys_, U, h)
        peak = np.abs(ref).max(axis=0)
        peak[peak == 0] = 1.0
        err = float((np.abs(got - ref) / peak)[:, seen].max())
        n_runs += 1
        grow = [str(w.message) for w in caught if issubclass(w.category, GrowthWarning)]
        if grow:
            print(f"{label:44s} {sys_.n_states:6d} {err:8.1e}   unstable, left out: {grow[0]}")
            continue
        worst = max(worst, err)
        print(f"{label:44s} {sys_.n_states:6d} {err:8.1e}", flush=True)
    print(f"{n_runs} time responses in {time.perf_counter() - t0:.0f} s; largest error of the "
          f"stable ones {worst:.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=24, help="random-coupled cases")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--time", action="store_true", help="check simulate instead (see above)")
    args = ap.parse_args()
    print(f"machine: {os.uname().machine}, {os.cpu_count()} cores; "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    if args.time:
        time_sweep(cases(args.cases, args.seed), args.seed)
        return
    print(f"{'case':44s} {'states':>6s} {'grid':16s} {'route':14s} {'err':>8s}   "
          "dense vs refined, p-c vs refined (where err > 1e-10)")
    worst, above, n_runs, t0 = 0.0, [], 0, time.perf_counter()
    worst_exact = 0.0
    for label, build in cases(args.cases, args.seed):
        sys_ = railrig.state_space(build())
        if not sys_.inputs or not sys_.outputs:
            continue
        for grid, f in GRIDS.items():
            frf = frequency_response(sys_, f)
            ref = dense(sys_, f)
            err = row_error(frf.values, ref)
            n_runs += 1
            worst = max(worst, err)
            extra = ""
            if err > EXPLAIN_ABOVE:
                ref2 = dense(sys_, f, refine=True)
                extra = (f"   {row_error(ref, ref2):.1e}, {row_error(peer(sys_, f), ref2):.1e}"
                         f" (railrig vs refined {row_error(frf.values, ref2):.1e})")
            if err > 1e-9:
                above.append(f"{label} [{grid}]")
            print(f"{label:44s} {sys_.n_states:6d} {grid:16s} {frf.method:14s} {err:8.1e}{extra}",
                  flush=True)
            if err > EXACT_ABOVE:
                fk, errs = exact_errors(sys_, f, {"railrig": frf.values, "dense": ref,
                                                  "refined": ref2}, ref2)
                print(f"{'':44s} against extended precision at {fk:.4g} Hz: "
                      + ", ".join(f"{k} {v:.1e}" for k, v in errs.items()), flush=True)
                worst_exact = max(worst_exact, errs["railrig"])
    print(f"{n_runs} responses in {time.perf_counter() - t0:.0f} s; largest error {worst:.1e}; "
          f"above 1e-9: {len(above)}{' (' + ', '.join(above) + ')' if above else ''}")
    if worst_exact:
        print(f"largest railrig error against the extended-precision solves: "
              f"{worst_exact:.1e}")


if __name__ == "__main__":
    main()
