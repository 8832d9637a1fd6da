"""Why the peers' 10⁶-step time responses cost what they cost (the family table's time rows).

``scipy.signal.lsim`` and ``control.forced_response`` (first-order hold) both discretise once
(one ``expm`` of the (n + 2m)-square Van Loan block) and then run a Python loop of one
vector–matrix product per step, storing the whole state record (steps × n float64: 800 MB
for 100 states and 10⁶ steps).  This script measures, for each time-row model, on the model's
own matrices and on the balanced realisation ``(S⁻¹AS, S⁻¹B, CS, D)`` that the family table
gave the peers:

1. **subnormal numbers** (|x| < 2.2e-308, 10–100× slower on x86 without flush-to-zero) in the
   discretised matrices and in the state over ``--steps`` steps;
2. **density** of the discretised Φ (nonzeros) and the cost of its ``expm``;
3. **the loop itself**: lsim's step ``x ← x Φᵀ + u_k Γ0ᵀ + u_{k+1} Γ1ᵀ`` timed in CPU time
   over ``--steps`` steps with the record already resident;
4. **memory first touch**: filling a record of the size the peers allocate, straight after
   another fill and after ``--idle`` seconds idle (on this virtual machine memory freed for a
   few seconds is handed back to the host and costs kernel time at its next first touch);
5. **the peers' call at ``--full-steps`` steps** on one model, with the memory fresh (as the
   family table had it) and pre-touched just before the call, wall / user / system time.

Run: ``.venv/bin/python benchmarks/peer_cost.py [--steps 20000] [--full-steps 1000000]
[--keep-memory]``.
"""

from __future__ import annotations

import argparse
import os
import time

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sps
from models import chain_model, random_bodies
from reference import Clock, keep_freed_memory

import railrig
from railrig.analysis.numerics import balanced

TINY = np.finfo(float).tiny


def subnormals(a) -> int:
    a = np.asarray(a)
    return int(np.count_nonzero((a != 0) & (np.abs(a) < TINY)))


def models():
    return {"chain-50": lambda: chain_model(50),
            "random-8": lambda: random_bodies(8, int(round(400 * 8 / 90))),
            "coach-on-stand": lambda: railrig.load_model("coach-on-stand"),
            "coach-hydraulic-stand": lambda: railrig.load_model("coach-hydraulic-stand")}


def foh_matrices(A, B, h):
    """lsim's discretisation: Φ, Γ0 − Γ1 (Bd0) and Γ1 (Bd1) from one Van Loan block."""
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n], M[:n, n:n + m], M[n:n + m, n + m:] = A * h, B * h, np.eye(m)
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:n + m] - E[:n, n + m:], E[:n, n + m:]


def drive(sys_, steps):
    """The family table's input: a random sine on every input (seeded)."""
    t = np.arange(steps) * 1e-3
    rng = np.random.default_rng(3)
    return t, np.column_stack([np.sin(2 * np.pi * (0.5 + 10 * rng.random()) * t + rng.random())
                               for _ in sys_.inputs])


def touch(nbytes: int) -> None:
    """Allocate, write and free ``nbytes`` (so that the next allocation of that size finds
    pages the host has backed)."""
    x = np.empty(max(1, nbytes // 8))
    x.fill(1.0)
    del x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="steps of the loop timings")
    ap.add_argument("--full-steps", type=int, default=1_000_000,
                    help="steps of the peers' calls in part 5 (0: skip part 5)")
    ap.add_argument("--idle", type=float, default=6.0, help="idle pause of part 4, s")
    ap.add_argument("--model", default="chain-50", help="model of part 5")
    ap.add_argument("--keep-memory", action="store_true",
                    help="run with glibc keeping freed memory in the process (as "
                         "families.py does; reference.keep_freed_memory)")
    args = ap.parse_args()
    if args.keep_memory:
        keep_freed_memory()
    load = os.getloadavg()[0]
    print(f"load average {load:.1f}; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}")
    print("\n1-3. subnormals, density, expm and lsim's loop per step (CPU time, record "
          f"resident), {args.steps} steps")
    print(f"{'model':22} {'matrices':9} {'n':>4} {'nnz Φ':>6} {'sub Φ,Γ0,Γ1':>12} "
          f"{'sub state':>9} {'expm ms':>7} {'µs/step':>7}")
    for name, build in models().items():
        sys_ = railrig.state_space(build())
        t, U = drive(sys_, args.steps)
        for label, s in (("model", sys_), ("balanced", balanced(sys_))):
            c0 = time.process_time()
            Ad, Bd0, Bd1 = foh_matrices(s.A, s.B, 1e-3)
            t_expm = time.process_time() - c0
            AdT, B0T, B1T = Ad.T.copy(), Bd0.T.copy(), Bd1.T.copy()
            x = np.zeros((args.steps, Ad.shape[0]))
            x.fill(0.0)                                     # resident before the loop
            c0 = time.process_time()
            for i in range(1, args.steps):
                x[i] = x[i - 1] @ AdT + U[i - 1] @ B0T + U[i] @ B1T
            per = (time.process_time() - c0) / (args.steps - 1)
            sub_m = subnormals(Ad) + subnormals(Bd0) + subnormals(Bd1)
            print(f"{name:22} {label:9} {Ad.shape[0]:4d} {np.count_nonzero(Ad):6d} "
                  f"{sub_m:12d} {subnormals(x):9d} {1e3 * t_expm:7.1f} {1e6 * per:7.2f}",
                  flush=True)

    sys_ = railrig.state_space(models()[args.model]())
    steps = args.full_steps or 1_000_000
    nbytes = steps * (sys_.n_states + 2 * len(sys_.outputs) + 2 * len(sys_.inputs)) * 8
    print(f"\n4. first touch of {nbytes / 1e6:.0f} MB (a record of {steps} steps of "
          f"{args.model}: states, outputs, inputs)")
    touch(nbytes)
    for pause in (0.0, args.idle):
        time.sleep(pause)
        with Clock() as c:
            touch(nbytes)
        print(f"  after {pause:4.1f} s idle: {c}", flush=True)

    if not args.full_steps:
        return
    print(f"\n5. the peers' calls on {args.model}, {steps} steps (model's matrices and "
          "balanced), memory fresh (after an idle pause) and pre-touched just before")
    t, U = drive(sys_, steps)
    bal = balanced(sys_)
    calls = {
        "lsim": lambda s: sps.lsim((s.A, s.B, s.C, s.D), U, t, interp=True),
        "forced_response": lambda s: control.forced_response(
            control.ss(s.A, s.B, s.C, s.D), t, U.T),
    }
    for peer, call in calls.items():
        for label, s in (("model", sys_), ("balanced", bal)):
            for memory in ("fresh", "pre-touched"):
                if memory == "fresh":
                    time.sleep(args.idle)
                else:
                    touch(nbytes)
                with Clock() as c:
                    call(s)
                print(f"  {peer:15} {label:9} {memory:11} {c}", flush=True)


if __name__ == "__main__":
    main()
