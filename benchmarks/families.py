"""Benchmark families: railrig against python-control + slycot in the same run, one table.

Families (generators in benchmarks/models.py): a banded chain of masses, random-coupled rigid
bodies (no band structure), the coach on each of its stands (library models), a train of
flexible coaches (rigid-finite-element carbodies), at about 100, 1 000 and 3 000 states.

FRF columns: ``railrig.frequency_response`` with the automatic route choice (the route it
took in brackets) and ``control.StateSpace.frequency_response`` (SLICOT TB05AD through slycot)
at 2 000 frequencies (0.1–60 Hz; 0.5–200 Hz for the chain), wall time (median of
``--repeat`` runs, default 3; ``--repeat-large``, default 1, above 2 000 states; above 2 000
states python-control is timed at ``--peer-frequencies`` and twice as many frequencies and
extrapolated linearly to the grid, marked ``~``), ratio,
and the largest difference of each from a dense LU solve of ``(sI − A) X = B`` at 20
frequencies spread over the grid (per output, relative to that output's largest |H|).
Time-response columns (rows up to ``--time-states`` states): 10⁶ steps of 1 ms (``--steps``) by
``railrig.simulate`` (first-order hold) against ``control.forced_response`` and
``scipy.signal.lsim`` (both first-order hold), the ratio to the faster peer and railrig's
largest difference from lsim relative to each output's peak.

Run: ``.venv/bin/python benchmarks/families.py [--sizes 100,1000,3000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import control
import numpy as np
import scipy.signal as sps
from models import chain_model, dense, random_bodies, row_error, train_model

import railrig
from railrig.analysis.frequency import frequency_response
from railrig.analysis.timeresp import simulate


def median_time(fn, repeat):
    times, result = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), result


def cases(sizes):
    """(family, label, model builder) for the requested approximate state counts."""
    out = []
    for n in sizes:
        out.append(("chain", f"chain-{n // 2}", lambda n=n: chain_model(n // 2)))
    for n in sizes:
        nb = max(2, round(n / 12))
        out.append(("random bodies", f"random-{nb}",
                    lambda nb=nb: random_bodies(nb, int(round(400 * nb / 90)))))
    for name in ("coach-on-stand", "coach-hydraulic-stand", "coach-on-roller-rig",
                 "coach-on-track"):
        out.append(("coach on stand", name, lambda name=name: railrig.load_model(name)))
    for n in sizes:
        if n < 400:
            continue                   # five coaches need at least 420 states
        coaches = 5 if n <= 1500 else 10
        seg = max(1, round(n / (12 * coaches)) - 6)
        out.append(("train", f"train-{coaches}x{seg}",
                    lambda c=coaches, s=seg: train_model(c, s)))
    return out


def time_row(sys_, steps):
    """(railrig s, faster peer s, railrig's error) for a 10⁶-step FOH response to random sines
    on every input.

    The peers are given the balanced realisation ``(S⁻¹AS, S⁻¹B, CS, D)`` (S a diagonal of
    powers of two, railrig.analysis.numerics.balanced: an exact similarity, the same response):
    on the unbalanced servo-hydraulic stand (|A| up to 4e12) lsim's matrix exponential loses
    2e-5 of the peak, which an extended-precision recursion shows (tests/test_timeresp.py);
    balancing does not change the peers' cost (dense matrices of the same size).  The error is
    railrig's largest difference from that lsim, per output relative to its peak."""
    from railrig.analysis.numerics import balanced

    t = np.arange(steps) * 1e-3
    rng = np.random.default_rng(3)
    U = np.column_stack([np.sin(2 * np.pi * (0.5 + 10 * rng.random()) * t + rng.random())
                         for _ in sys_.inputs])
    arrays = {name: U[:, j] for j, name in enumerate(sys_.inputs)}
    bal = balanced(sys_)
    simulate(sys_, t[:2000], {k: v[:2000] for k, v in arrays.items()})      # warm-up
    t0 = time.perf_counter()
    ours = simulate(sys_, t, arrays, method="foh")
    t_rr = time.perf_counter() - t0
    Y = np.column_stack([ours[o] for o in sys_.outputs])
    t0 = time.perf_counter()
    _, y_l, _ = sps.lsim((bal.A, bal.B, bal.C, bal.D), U, t, interp=True)
    t_l = time.perf_counter() - t0
    t0 = time.perf_counter()
    control.forced_response(control.ss(bal.A, bal.B, bal.C, bal.D), t, U.T)
    t_c = time.perf_counter() - t0
    peak = np.abs(y_l).max(axis=0)
    live = peak > 1e-12 * peak.max()
    err = float(np.max(np.abs(Y[:, live] - y_l[:, live]) / peak[live]))
    return t_rr, min(t_l, t_c), err


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,1000,3000",
                    help="approximate state counts, comma-separated")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    ap.add_argument("--peer-frequencies", type=int, default=200,
                    help="above 2 000 states, time python-control at this many and twice as "
                         "many frequencies and extrapolate to the grid (0: the whole grid; "
                         "it took 1 063 s for the 3 000-state chain on the loaded machine)")
    ap.add_argument("--repeat-large", type=int, default=1,
                    help="runs per timing for rows above 2 000 states")
    ap.add_argument("--steps", type=int, default=1_000_000, help="time-response steps")
    ap.add_argument("--time-states", type=int, default=130,
                    help="time responses for rows up to this many states (130: the "
                         "coach rows, the hydraulic stand included)")
    ap.add_argument("--only", default="", help="run only families containing this text")
    args = ap.parse_args()
    sizes = [int(x) for x in args.sizes.split(",") if x]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {load:.1f} at start; OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}; median of {args.repeat} "
          f"({args.repeat_large} above 2 000 states)")
    head = (f"{'family':15} {'model':24} {'states':>6} {'route':>14} {'railrig s':>9} "
            f"{'p-c s':>8} {'ratio':>6} {'err rr':>8} {'err p-c':>8} | "
            f"{'sim s':>6} {'peer s':>7} {'ratio':>6} {'err':>7}")
    print(head)
    print("-" * len(head))
    for family, label, build in cases(sizes):
        if args.only and args.only not in family:
            continue
        sys_ = railrig.state_space(build())
        if not sys_.inputs or not sys_.outputs:
            print(f"{family:15} {label:24} {sys_.n_states:6d}   (no input/output channels)")
            continue
        fam_f = np.geomspace(0.5, 200.0, 2000) if family == "chain" else np.linspace(
            0.1, 60.0, 2000)
        ct = control.ss(sys_.A, sys_.B, sys_.C, sys_.D)
        omega = 2 * np.pi * fam_f
        frequency_response(sys_, fam_f[:5])
        ct.frequency_response(omega[:5])
        repeat = args.repeat if sys_.n_states <= 2000 else args.repeat_large
        t_rr, ours = median_time(lambda s=sys_, f=fam_f: frequency_response(s, f), repeat)
        sub = np.linspace(0, len(fam_f) - 1, 20).astype(int)
        mark = " "
        if sys_.n_states > 2000 and args.peer_frequencies:
            # python-control's cost is a fixed part (one Hessenberg reduction) plus a part per
            # frequency: timed at k and 2k frequencies (k = --peer-frequencies) and
            # extrapolated to the whole grid (marked ~); its accuracy is taken at the 20
            # reference frequencies
            k = args.peer_frequencies
            t_k, _ = median_time(lambda c=ct, w=omega[:k]: c.frequency_response(w), repeat)
            t_2k, _ = median_time(lambda c=ct, w=omega[:2 * k]: c.frequency_response(w),
                                  repeat)
            per = max(t_2k - t_k, 0.0) / k
            t_ct = max(t_k - k * per, 0.0) + len(omega) * per
            resp = ct.frequency_response(omega[sub])
            theirs = np.zeros((len(sys_.outputs), len(sys_.inputs), len(fam_f)), dtype=complex)
            theirs[:, :, sub] = resp.magnitude * np.exp(1j * resp.phase)
            mark = "~"
        else:
            t_ct, resp = median_time(lambda c=ct, w=omega: c.frequency_response(w), repeat)
            theirs = resp.magnitude * np.exp(1j * resp.phase)
        ref = dense(sys_, fam_f[sub])
        e_rr = row_error(ours.values[:, :, sub], ref)
        e_ct = row_error(theirs[:, :, sub], ref)
        line = (f"{family:15} {label:24} {sys_.n_states:6d} {ours.method:>14} {t_rr:9.3f} "
                f"{mark}{t_ct:7.2f} {t_ct / t_rr:6.1f} {e_rr:8.1e} {e_ct:8.1e} | ")
        if sys_.n_states <= args.time_states:
            t_sim, t_peer, e_sim = time_row(sys_, args.steps)
            line += f"{t_sim:6.2f} {t_peer:7.2f} {t_peer / t_sim:6.1f} {e_sim:7.1e}"
        else:
            line += f"{'':6} {'':7} {'':6} {'':7}"
        print(line, flush=True)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.1f} at the end")


if __name__ == "__main__":
    main()
