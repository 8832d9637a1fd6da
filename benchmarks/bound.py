"""Benchmark: the 1 080-state random-coupled model (90 rigid bodies, 400 random spring/damper
elements, 4 force inputs, 6 acceleration outputs, 2 000 frequencies 0.1–60 Hz) — railrig's
automatic frequency response and modal_analysis against the bound they cannot beat, one
``numpy.linalg.eig`` (eigenvalues and right vectors) plus the GEMM of the modal sum
``(C V) diag(1/(s − λ)) (V⁻¹ B)`` over all frequencies, and against python-control + slycot.
The geev call with left and right vectors is timed as well, and geev with right vectors only
plus the left vectors derived from them for the companion form of symmetric M, C, K
(railrig.equations.companion; what frequency_response and modal_analysis make when A is that
form), both in LAPACK's real packing as the modal frequency response uses them
(``eig_packed``, no complex copies); and each route the other way (with geev's own left
vectors), interleaved with the rest, with the per-round ratios of the pairs.

Medians of ``--repeat`` runs (default 3), every measurement interleaved with the others so
that a change of the machine's load affects all alike; the load average is printed.

Every goal is printed with "met" or "NOT MET".  The number of BLAS threads is the caller's
(``OMP_NUM_THREADS``/``OPENBLAS_NUM_THREADS``): railrig and python-control get the same.

The per-stage split of the automatic frequency response is printed as well (wall time of
each stage, medians of ``--repeat`` runs after the timed rounds; stages nest, so the indented
ones are parts of the one above): route choice, balancing, the companion-form check, geev
itself, the derived left vectors, the expansion of LAPACK's packed vectors, the
biorthogonality check, ``C V`` and ``V⁻¹ B``, the modal GEMM, the a-priori rounding bound,
the refinement at the probes, the labelled result.

For large models ``--peer-frequencies K`` times python-control at K and 2K frequencies and
extrapolates to the grid (a fixed part, the Hessenberg reduction, plus a part per frequency;
as benchmarks/families.py does above 2 000 states), and ``--quick`` leaves out the routes
other than geev (right vectors + derived left), the bound and the automatic frequency response.

Run: ``.venv/bin/python benchmarks/bound.py [--bodies 90 --elements 400] [--train 5x11]``;
the 3 000-state random model: ``--bodies 250 --elements 1111 --repeat 1 --peer-frequencies
200 --quick``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import os
import time
from unittest import mock

import control
import numpy as np
from models import random_bodies, row_error, train_model

import railrig
from railrig.analysis import frequency as fr
from railrig.analysis import modal as modal_module
from railrig.analysis.frequency import frequency_response
from railrig.analysis.modal import modal_analysis
from railrig.analysis.numerics import balanced, balancing_scale
from railrig.equations import companion as companion_module
from railrig.equations.companion import companion_form, eig_packed

GEEV_R = "geev right vectors + derived left"
#: (label, owner, attribute, depth) of the timed stages of the automatic frequency response
STAGES = [("route choice (cost estimates)", fr, "route_costs", 0),
          ("balancing (gebal scale)", fr, "_balancing_scale", 0),
          ("balanced system", fr, "_balanced", 0),
          ("companion-form check", fr, "companion_form", 0),
          ("modal form", fr.ModalForm, "__init__", 0),
          ("eigendecomposition", fr, "eig_packed", 1),
          ("geev (LAPACK)", None, "geev", 2),
          ("derived left vectors", companion_module.CompanionForm, "left_vectors", 2),
          ("biorthogonality check", fr, "_left_inverse", 1),
          ("V⁻¹ B (with refinement)", fr.ModalForm, "_left_times", 1),
          ("evaluate_auto", fr.ModalForm, "evaluate_auto", 0),
          ("modal GEMM", fr.ModalForm, "evaluate", 1),
          ("rounding bound", fr.ModalForm, "rounding_bound", 1),
          ("refinement at the probes", fr.ModalForm, "evaluate_refined", 1),
          ("labelled result", fr, "label_response", 0)]


@contextlib.contextmanager
def stage_timers(acc):
    """Wrap every stage of STAGES (and LAPACK geev as eig_packed calls it) with a timer
    adding its wall time to ``acc[label]``."""
    def timed(label, fn):
        @functools.wraps(fn)
        def run(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                acc[label] += time.perf_counter() - t0
        return run

    get = companion_module.sla.get_lapack_funcs

    def lapack_funcs(names, arrays=()):
        funcs = get(names, arrays)
        if tuple(names) == ("geev", "geev_lwork"):
            return (timed("geev (LAPACK)", funcs[0]), funcs[1])
        return funcs

    with contextlib.ExitStack() as stack:
        for label, owner, name, _ in STAGES:
            if owner is not None:
                stack.enter_context(mock.patch.object(owner, name,
                                                      timed(label, getattr(owner, name))))
        stack.enter_context(mock.patch.object(companion_module.sla, "get_lapack_funcs",
                                              lapack_funcs))
        yield


def print_stage_split(run, repeat):
    """The median per-stage split of ``repeat`` runs of ``run`` (the automatic FRF)."""
    rounds, totals = [], []
    for _ in range(repeat):
        acc = collections.defaultdict(float)
        with stage_timers(acc):
            t0 = time.perf_counter()
            run()
            totals.append(time.perf_counter() - t0)
        rounds.append(acc)
    total = float(np.median(totals))
    print(f"  per-stage split of the automatic frequency response (median of {repeat}; "
          f"whole call {total:.3f} s with the timers):")
    top = 0.0
    for label, _, _, depth in STAGES:
        v = float(np.median([r.get(label, 0.0) for r in rounds]))
        top += v if depth == 0 else 0.0
        if v > 0:
            print(f"    {'  ' * depth}{label:{40 - 2 * depth}s} {v * 1e3:8.1f} ms")
    geev = float(np.median([r.get("geev (LAPACK)", 0.0) for r in rounds]))
    print(f"    {'other (unwrapped code)':40s} {(total - top) * 1e3:8.1f} ms")
    print(f"    {'everything besides geev':40s} {(total - geev) * 1e3:8.1f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bodies", type=int, default=90)
    ap.add_argument("--elements", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--peer-frequencies", type=int, default=0,
                    help="time python-control at K and 2K frequencies and extrapolate to the "
                         "grid (0: the whole grid)")
    ap.add_argument("--quick", action="store_true",
                    help="only geev (right + derived left), the bound, the automatic "
                         "frequency response and python-control")
    ap.add_argument("--train", default="",
                    help="COACHESxSEGMENTS: a train of flexible coaches (benchmarks/models.py, "
                         "e.g. 5x11, the 1 020-state row of families.py) instead of the "
                         "random-coupled bodies")
    args = ap.parse_args()
    if args.train:
        coaches, segments = (int(v) for v in args.train.lower().split("x"))
        sys_ = railrig.state_space(train_model(coaches, segments))
    else:
        sys_ = railrig.state_space(random_bodies(args.bodies, args.elements))
    f = np.linspace(0.1, 60.0, 2000)
    s = 2j * np.pi * f
    A, B, C = sys_.A, sys_.B, sys_.C
    print(f"{sys_.name}: {sys_.n_states} states, {np.count_nonzero(A) / A.size:.1%} "
          f"non-zeros in A, {B.shape[1]} inputs, {C.shape[0]} outputs, {len(f)} frequencies; "
          f"load average {os.getloadavg()[0]:.1f}")

    def bound():
        lam, V = np.linalg.eig(A)
        CV, WB = C @ V, np.linalg.solve(V, B)
        G = 1.0 / (s[:, None] - lam[None, :])                      # (F, n)
        K = (CV.T[:, :, None] * WB[:, None, :]).reshape(len(lam), -1)
        return G @ K

    ct = control.ss(A, B, C, sys_.D)
    scale = balancing_scale(A)
    Ab = balanced(sys_, scale).A
    companion = companion_form(sys_)
    print(f"  state matrix in plain companion form of symmetric M, C, K: {companion is not None}")
    derived = companion.with_scale(scale) if companion is not None else None

    def frf_geev_left():
        with mock.patch.object(fr, "DERIVE_LEFT_VECTORS", False):
            return frequency_response(sys_, f)

    def modal_both_sets():
        with mock.patch.object(modal_module, "companion_form", lambda system: None):
            return modal_analysis(sys_)

    runs = {"eig": lambda: np.linalg.eig(A),
            "geev with left and right vectors": lambda: eig_packed(Ab),
            "geev right vectors + derived left": lambda: eig_packed(Ab, derived),
            "eig + solve + GEMM (bound)": bound,
            "railrig frequency_response (auto)": lambda: frequency_response(sys_, f),
            "the same, geev's left vectors": frf_geev_left,
            "railrig modal_analysis": lambda: modal_analysis(sys_),
            "modal_analysis, geev left vectors": modal_both_sets,
            "python-control frequency_response": lambda: ct.frequency_response(2 * np.pi * f)}
    if args.peer_frequencies:
        kp = args.peer_frequencies

        def peer_extrapolated():
            # a fixed part plus a part per frequency, from kp and 2 kp frequencies
            t0 = time.perf_counter()
            ct.frequency_response(2 * np.pi * f[:kp])
            t_k = time.perf_counter() - t0
            t0 = time.perf_counter()
            out = ct.frequency_response(2 * np.pi * f[:2 * kp])
            per = max(time.perf_counter() - t0 - t_k, 0.0) / kp
            peer_extrapolated.estimate = max(t_k - kp * per, 0.0) + len(f) * per
            return out

        runs["python-control frequency_response"] = peer_extrapolated
    if args.quick:
        for key in ("eig", "geev with left and right vectors", "the same, geev's left vectors",
                    "railrig modal_analysis", "modal_analysis, geev left vectors"):
            runs.pop(key)
    # warm-up (the GEMM rate of the route model, measured once per process; LAPACK wrappers)
    frequency_response(sys_, f[:5])
    ct.frequency_response(2 * np.pi * f[:5])
    times = {k: [] for k in runs}
    cpu = {k: [] for k in runs}    # CPU time of the process: less sensitive to the others' load
    out = {}
    for _ in range(args.repeat):
        for k, fn in runs.items():
            c0, t0 = time.process_time(), time.perf_counter()
            out[k] = fn()
            times[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
            if getattr(fn, "estimate", None) is not None:
                times[k][-1] = cpu[k][-1] = fn.estimate
    med = {k: float(np.median(v)) for k, v in times.items()}
    for k, v in med.items():
        print(f"  {k:36s} {v:8.3f} s")
    frf = out["railrig frequency_response (auto)"]
    print(f"  route: {frf.method} — {frf.attrs['route_reason']}")
    t_frf = med["railrig frequency_response (auto)"]
    sub = np.linspace(0, len(f) - 1, 20).astype(int)
    n = sys_.n_states
    h = frf.values
    ref = np.stack([C @ np.linalg.solve(sk * np.eye(n) - A, B) + sys_.D for sk in s[sub]], -1)
    worst = row_error(h[:, :, sub], ref)     # outputs zero in the reference: absolute
    r_bound = t_frf / med["eig + solve + GEMM (bound)"]
    r_peer = med["python-control frequency_response"] / t_frf
    goals = [(f"FRF (auto) {t_frf:.3f} s for {len(f)} frequencies", "< 1 s", t_frf < 1.0),
             (f"FRF / bound {r_bound:.2f}", "<= 1.5", r_bound <= 1.5)]
    if "railrig modal_analysis" in med:
        r_modal = med["railrig modal_analysis"] / med["eig"]
        goals.append((f"modal_analysis / eig {r_modal:.2f}", "<= 1.5", r_modal <= 1.5))
    goals += [(f"python-control / railrig FRF {r_peer:.1f}x", ">= 10x", r_peer >= 10.0),
              (f"railrig vs dense LU at 20 frequencies {worst:.1e}", "<= 1e-9",
               worst <= 1e-9)]
    print("  goals:")
    for what, goal, met in goals:
        print(f"    {what:52s} goal {goal:8s} {'met' if met else 'NOT MET'}")
    # the ceiling of any route that needs a complete eigendecomposition: python-control's
    # time over geev's right vectors alone (plus the derived left ones)
    peer = med["python-control frequency_response"]
    print(f"  python-control / (geev right + derived left) {peer / med[GEEV_R]:.1f}x: the "
          f"largest ratio any route with a complete eigendecomposition of the whole system can "
          f"reach here{' (python-control extrapolated)' if args.peer_frequencies else ''}"
          + (f"; the automatic route solved independent parts instead ({frf.attrs['parts']})"
             if "parts" in frf.attrs else ""))
    print_stage_split(lambda: frequency_response(sys_, f), args.repeat)
    if args.quick:
        print(f"  load average {os.getloadavg()[0]:.1f} at the end")
        return
    # the shortest runs: a run is only ever slowed down by the machine's other work, and the
    # difference of two medians taken under load can come out negative
    best = {k: float(np.min(v)) for k, v in times.items()}
    geev = best["geev with left and right vectors"]
    geev_r = best[GEEV_R]
    auto = best["railrig frequency_response (auto)"]
    geev_left = best["the same, geev's left vectors"]
    print(f"  shortest runs: frequency_response {auto:.3f} s ({auto - geev_r:.3f} s besides geev "
          f"right + derived left; left vectors are derived where A is the companion form), "
          f"with geev's left vectors {geev_left:.3f} s ({geev_left - geev:.3f} s besides geev "
          f"both); modal_analysis {best['railrig modal_analysis'] - geev_r:.3f} s "
          f"besides geev right + derived left")
    for new, old in (("geev right vectors + derived left", "geev with left and right vectors"),
                     ("railrig frequency_response (auto)", "the same, geev's left vectors"),
                     ("railrig modal_analysis", "modal_analysis, geev left vectors")):
        wall = np.array(times[new]) / np.array(times[old])
        proc = np.array(cpu[new]) / np.array(cpu[old])
        print(f"  {new} / {old}, per round: wall median {np.median(wall):.3f} "
              f"({wall.min():.2f}–{wall.max():.2f}), CPU median {np.median(proc):.3f} "
              f"({proc.min():.2f}–{proc.max():.2f})")
    print(f"  load average {os.getloadavg()[0]:.1f} at the end; BLAS threads "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', os.environ.get('OMP_NUM_THREADS', 'unset'))}")


if __name__ == "__main__":
    main()
