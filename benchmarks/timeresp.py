"""Benchmark: railrig.simulate against scipy.signal.lsim and python-control forced_response.

The coach on the stand (84 states), all 8 actuators driven by the same swept sine delayed as a
track profile at 30 m/s would reach them (so every input is active), all outputs, 10⁶ steps of
1 ms (1 000 s).  All three use first-order-hold (piecewise-linear) inputs: lsim with
``interp=True``, forced_response (linear interpolation) and railrig ``method="foh"``.

Reported: wall time of each (railrig with the same sampled input record as the peers, and
with the signals evaluated inside the run), the ratio to the faster peer, and the maximum
difference of the excited outputs, per output relative to its peak.  ``--steps`` shortens
the record (the peers' cost is linear in it).  Freed memory is kept in the process and a
block of the record's size is written before each timed call (reference.keep_freed_memory:
on the shared virtual machine the first touch of memory handed back to the host costs
seconds per gigabyte, which would otherwise fall on whichever call allocates next).

Run: ``.venv/bin/python benchmarks/timeresp.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np
import scipy.signal as sps
from reference import keep_freed_memory, touch

import railrig
from railrig.analysis.signals import Chirp
from railrig.analysis.stochastic import track_delays
from railrig.analysis.timeresp import simulate, simulate_stream


def rel_diff(a, b, units):
    """max |a − b| per output relative to the larger peak of the two; outputs whose peak is
    below 1e-12 of the largest peak among outputs of the same unit are not excited by this
    drive (lateral outputs under vertical actuators: rounding-level values only) and are
    left out (NaN)."""
    peak = np.maximum(np.abs(a).max(axis=0), np.abs(b).max(axis=0))
    out = np.full(a.shape[1], np.nan)
    for u in set(units):
        cols = np.array([k for k, v in enumerate(units) if v == u])
        ref = peak[cols].max()
        live = cols[peak[cols] > 1e-12 * ref] if ref > 0 else cols[:0]
        out[live] = np.abs(a[:, live] - b[:, live]).max(axis=0) / peak[live]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1_000_000)
    ap.add_argument("--dt", type=float, default=1e-3)
    args = ap.parse_args()
    keep_freed_memory()
    model = railrig.load_model("coach-on-stand")
    sys_ = railrig.state_space(model)
    n, dt = args.steps, args.dt
    t = np.arange(n) * dt
    base = Chirp(0.5, 20.0, t[-1], 0.002, "log")
    delays = track_delays(model, 30.0)
    signals = {name: base.delayed(delays[name]) for name in sys_.inputs}
    U = np.column_stack([signals[name](t) for name in sys_.inputs])
    record = n * (sys_.n_states + 2 * len(sys_.outputs) + 2 * len(sys_.inputs)) * 8

    # warm-up of all three on a short record (first-call imports and allocations)
    short = slice(0, 2000)
    simulate(sys_, t[short], signals)
    sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U[short], t[short], interp=True)
    control.forced_response(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), t[short], U[short].T)

    # the same sampled input record as the peers get (apples to apples) ...
    arrays = {name: U[:, j] for j, name in enumerate(sys_.inputs)}
    touch(record)
    t0 = time.perf_counter()
    ours = simulate(sys_, t, arrays)
    t_rr = time.perf_counter() - t0
    Y = np.column_stack([ours[o] for o in sys_.outputs])
    # ... and the signals themselves, evaluated chunk by chunk inside the run
    touch(record)
    t0 = time.perf_counter()
    simulate(sys_, t, signals)
    t_sig = time.perf_counter() - t0

    touch(record)
    t0 = time.perf_counter()
    peak = None
    for part in simulate_stream(sys_, dt, n, signals):
        m = np.max(np.abs(np.column_stack([part[o].values for o in sys_.outputs])), axis=0)
        peak = m if peak is None else np.maximum(peak, m)
    t_stream = time.perf_counter() - t0

    touch(record)
    t0 = time.perf_counter()
    _, y_lsim, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U, t, interp=True)
    t_lsim = time.perf_counter() - t0

    touch(record)
    t0 = time.perf_counter()
    resp = control.forced_response(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), t, U.T)
    t_ct = time.perf_counter() - t0
    y_ct = resp.outputs.T

    best = min(t_lsim, t_ct)
    units = list(sys_.output_units)
    d_l = rel_diff(Y, y_lsim, units)
    d_c = rel_diff(Y, y_ct, units)
    d_lc = rel_diff(y_ct, y_lsim, units)
    print(f"coach-on-stand: {sys_.n_states} states, {len(sys_.inputs)} driven inputs, "
          f"{len(sys_.outputs)} outputs, {n} steps of {dt:g} s")
    print(f"  railrig simulate          {t_rr:8.2f} s   (same sampled inputs as the peers)")
    print(f"  railrig simulate          {t_sig:8.2f} s   (signals evaluated in the run)")
    print(f"  railrig simulate_stream   {t_stream:8.2f} s   (signals, outputs only, chunks)")
    print(f"  scipy.signal.lsim         {t_lsim:8.2f} s")
    print(f"  control.forced_response   {t_ct:8.2f} s")
    print(f"  ratio to the faster peer  {best / t_rr:8.1f}x (signals {best / t_sig:.1f}x, "
          f"streaming {best / t_stream:.1f}x)")
    live = ~np.isnan(d_l)
    print(f"  max difference per excited output ({int(live.sum())} of {len(live)}), relative "
          f"to its peak: railrig vs lsim max {np.nanmax(d_l):.1e}, median "
          f"{np.nanmedian(d_l):.1e}; railrig vs forced_response {np.nanmax(d_c):.1e}; "
          f"forced_response vs lsim {np.nanmax(d_lc):.1e}")
    worst = sys_.outputs[int(np.nanargmax(d_l))]
    print(f"  largest railrig-lsim difference at output '{worst}'")
    print(f"target >= 5x: {'met' if best / t_rr >= 5 else 'NOT met'}")


if __name__ == "__main__":
    main()
