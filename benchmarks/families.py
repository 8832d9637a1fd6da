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
Time-response table (rows up to ``--time-states`` states; ``--time-only`` prints only it):
10⁶ steps of 1 ms (``--steps``) by ``railrig.simulate`` (first-order hold) against each
peer's documented call on the model's own matrices, ``scipy.signal.lsim`` (``interp=True``)
and ``control.forced_response``, and lsim once more on the balanced realisation (see
:func:`time_row`); wall and CPU time of each, the ratio to the faster peer, and every route's
error against an extended-precision recursion (benchmarks/reference.py) over the first
``--reference-steps`` steps.  The script restarts itself once so that glibc keeps freed
memory in the process (reference.keep_freed_memory: on the shared virtual machine the first
touch of memory returned to the host costs seconds per gigabyte, measured by
benchmarks/peer_cost.py).

Run: ``.venv/bin/python benchmarks/families.py [--sizes 100,1000,3000] [--repeat 3]
[--time-only]``.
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
from reference import Clock, extended_precision_foh, keep_freed_memory, relative_error, touch

import railrig
from railrig.analysis.frequency import frequency_response
from railrig.analysis.numerics import balanced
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


def time_row(sys_, steps, reference_steps):
    """One time-response row: a 10⁶-step first-order-hold response to random sines on every
    input by railrig.simulate and by each peer's documented call on the model's own matrices
    (``scipy.signal.lsim((A, B, C, D), U, t, interp=True)``,
    ``control.forced_response(control.ss(A, B, C, D), t, U.T)``), and lsim once more on the
    balanced realisation ``(S⁻¹AS, S⁻¹B, CS, D)`` (S a diagonal of powers of two: an exact
    similarity, the same response, the same cost — peer_cost.py): on the servo-hydraulic
    stand (|A| up to 4e12) lsim's matrix exponential of the model's matrices loses 2e-5 of
    the peak, and the balanced call is what a user would do who knew it.

    Each call's wall and CPU time; each one's error against the extended-precision
    recursion over the first ``reference_steps`` steps (per output relative to its peak);
    railrig's largest difference from the balanced lsim over the whole record.  Before each
    timed call a block of the record's size is written and freed (resident pages, see
    reference.keep_freed_memory)."""
    t = np.arange(steps) * 1e-3
    rng = np.random.default_rng(3)
    U = np.column_stack([np.sin(2 * np.pi * (0.5 + 10 * rng.random()) * t + rng.random())
                         for _ in sys_.inputs])
    arrays = {name: U[:, j] for j, name in enumerate(sys_.inputs)}
    bal = balanced(sys_)
    record = steps * (sys_.n_states + 2 * len(sys_.outputs) + 2 * len(sys_.inputs)) * 8
    simulate(sys_, t[:2000], {k: v[:2000] for k, v in arrays.items()})      # warm-up
    sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U[:2000], t[:2000], interp=True)
    control.forced_response(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), t[:2000],
                            U[:2000].T)
    row = {}
    touch(record)
    with Clock() as c:
        ours = simulate(sys_, t, arrays, method="foh")
    Y = np.column_stack([ours[o] for o in sys_.outputs])
    row["railrig"] = (c, Y)
    del ours
    for peer, s in (("lsim", sys_), ("lsim balanced", bal)):
        touch(record)
        with Clock() as c:
            _, y, _ = sps.lsim((s.A, s.B, s.C, s.D), U, t, interp=True)
        row[peer] = (c, y.reshape(steps, -1))
        del y
    touch(record)
    with Clock() as c:
        resp = control.forced_response(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), t, U.T)
    row["forced_response"] = (c, np.asarray(resp.outputs).reshape(-1, steps).T.copy())
    del resp
    k = min(reference_steps, steps)
    ref = extended_precision_foh(sys_, U[:k], 1e-3)
    errors = {name: relative_error(y[:k], ref) for name, (_, y) in row.items()}
    full = relative_error(Y, row["lsim balanced"][1])
    return {name: c for name, (c, _) in row.items()}, errors, full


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
    ap.add_argument("--reference-steps", type=int, default=10_000,
                    help="steps of the extended-precision reference of the time rows")
    ap.add_argument("--time-only", action="store_true",
                    help="only the time-response table (no FRF columns)")
    ap.add_argument("--only", default="", help="run only families containing this text")
    args = ap.parse_args()
    sizes = [int(x) for x in args.sizes.split(",") if x]
    kept = keep_freed_memory()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load average {load:.1f} at start; OMP_NUM_THREADS="
          f"{os.environ.get('OMP_NUM_THREADS', 'unset')}; median of {args.repeat} "
          f"({args.repeat_large} above 2 000 states); freed memory kept in the process: "
          f"{'yes' if kept else 'no (no glibc)'}")
    rows = []
    if not args.time_only:
        head = (f"{'family':15} {'model':24} {'states':>6} {'route':>14} {'railrig s':>9} "
                f"{'p-c s':>8} {'ratio':>6} {'err rr':>8} {'err p-c':>8}")
        print(head)
        print("-" * len(head))
    for family, label, build in cases(sizes):
        if args.only and args.only not in family:
            continue
        sys_ = railrig.state_space(build())
        if not sys_.inputs or not sys_.outputs:
            if not args.time_only:
                print(f"{family:15} {label:24} {sys_.n_states:6d}   (no input/output channels)")
            continue
        if sys_.n_states <= args.time_states:
            rows.append((label, sys_))
        if args.time_only:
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
        print(f"{family:15} {label:24} {sys_.n_states:6d} {ours.method:>14} {t_rr:9.3f} "
              f"{mark}{t_ct:7.2f} {t_ct / t_rr:6.1f} {e_rr:8.1e} {e_ct:8.1e}", flush=True)
    if rows:
        print(f"\ntime responses: {args.steps} steps of 1 ms, first-order hold, random sines "
              "on every input; wall s (CPU s of all threads); peers on the model's matrices "
              "(lsim also on the balanced realisation, 'bal'); ratio = faster peer on the "
              "model's matrices / railrig, wall (CPU); errors against the extended-precision "
              f"recursion over the first {args.reference_steps} steps, per output relative "
              "to its peak; 'rr-bal' railrig against lsim bal over the whole record")
        head = (f"{'model':22} {'states':>6} {'railrig s':>14} {'lsim s':>14} "
                f"{'forced_resp s':>14} {'lsim bal s':>14} {'ratio':>11} {'err rr':>8} "
                f"{'err lsim':>8} {'err f_r':>8} {'err bal':>8} {'rr-bal':>8}")
        print(head)
        print("-" * len(head))
    if rows:
        # the heap grown once to twice the largest record, so that later records reuse
        # resident pages (reference.keep_freed_memory)
        touch(2 * max(args.steps * (s.n_states + 2 * len(s.outputs) + 2 * len(s.inputs)) * 8
                      for _, s in rows))
    for label, sys_ in rows:
        clocks, err, full = time_row(sys_, args.steps, args.reference_steps)
        peer = min(("lsim", "forced_response"), key=lambda k: clocks[k].wall)
        cell = {k: f"{c.wall:6.2f} ({c.cpu:5.2f})" for k, c in clocks.items()}
        ratio = (f"{clocks[peer].wall / clocks['railrig'].wall:4.1f} "
                 f"({clocks[peer].cpu / clocks['railrig'].cpu:4.1f})")
        print(f"{label:22} {sys_.n_states:6d} {cell['railrig']:>14} {cell['lsim']:>14} "
              f"{cell['forced_response']:>14} {cell['lsim balanced']:>14} {ratio:>11} "
              f"{err['railrig']:8.1e} {err['lsim']:8.1e} {err['forced_response']:8.1e} "
              f"{err['lsim balanced']:8.1e} {full:8.1e}", flush=True)
        system = max(c.system for c in clocks.values())
        if system > max(0.05, 0.1 * min(c.cpu for c in clocks.values())):
            print(f"{'':29}(kernel time up to {system:.2f} s in a call: memory first touch)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.1f} at the end")


if __name__ == "__main__":
    main()
