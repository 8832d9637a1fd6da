"""Controllability of a ≥ 500-state model: railrig against python-control and slycot.

The model is a "star" of springs and masses with a known answer: a hub mass on a spring to
ground, two identical chains of ``n_branch`` masses hanging from it, a force on the hub.  Swapping
the two branches is a symmetry that the force respects, so every antisymmetric mode (hub at
rest, ``a_i = −b_i``) is uncontrollable and every symmetric one is controllable (a chain driven at
one end, Gladwell 2004 §4.3):

    controllable dimension = 2 (1 + n_branch)   of   2 (1 + 2 n_branch) states.

A plain chain of the same length driven at one end (fully controllable) is the second case.
Each routine is timed in the same run and its verdict compared with the exact answer:

* railrig ``structure_analysis`` (modal/PBH tests per mode, Kalman blocks from invariant
  subspaces) and railrig's orthogonal staircase (``controllable_subspace``);
* python-control ``ctrb`` + ``numpy.linalg.matrix_rank`` (the Kalman matrix);
* slycot ``ab01nd`` (SLICOT orthogonal staircase, default tolerance) on the balanced system;
* python-control ``gram`` (SLICOT SB03MD) + ``matrix_rank`` of the Gramian.

Run: ``.venv/bin/python benchmarks/structure.py [--branch 125] [--repeat 3] [--threads 1]``.
Every routine runs with the same number of BLAS threads (default one: on a shared, loaded
machine threaded BLAS spends most of its time waiting for its threads).
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np
import scipy.linalg as sla
import slycot

import railrig
from railrig.analysis.controllability import controllable_subspace, structure_analysis


def star_document(n_branch: int, m: float = 100.0, k: float = 1.0e5, c: float = 40.0) -> dict:
    """Hub on a spring to ground with two identical branches of ``n_branch`` masses."""
    bodies = [{"name": "hub", "mass": 2 * m, "inertia": [1, 1, 1], "position": [0, 0, 0],
               "dofs": ["z"]}]
    elements = [{"name": "k_hub", "body_i": "ground", "point_i": [0, 0, -0.5], "body_j": "hub",
                 "axis": [0, 0, 1], "k": k, "c": c}]
    for br, sx in (("a", 1.0), ("b", -1.0)):
        prev = "hub"
        for i in range(1, n_branch + 1):
            name = f"{br}{i}"
            bodies.append({"name": name, "mass": m, "inertia": [1, 1, 1],
                           "position": [sx * i, 0, 0], "dofs": ["z"]})
            elements.append({"name": f"k_{name}", "body_i": prev,
                             "point_i": [sx * (i - 0.5), 0, 0], "body_j": name,
                             "axis": [0, 0, 1], "k": k, "c": c})
            prev = name
    return {"format": "railrig/1", "name": f"star-{n_branch}", "bodies": bodies,
            "elements": elements,
            "inputs": [{"name": "F_hub", "type": "force", "body": "hub", "point": [0, 0, 0],
                        "direction": [0, 0, 1]}],
            "outputs": [{"name": "z_a_end", "type": "displacement", "body": f"a{n_branch}",
                         "point": [n_branch, 0, 0], "direction": [0, 0, 1]}]}


def chain_document(n: int, m: float = 100.0, k: float = 1.0e5, c: float = 40.0) -> dict:
    """A chain of ``n`` masses to ground, force on the last one."""
    bodies = [{"name": f"m{i}", "mass": m, "inertia": [1, 1, 1], "position": [0, 0, float(i)],
               "dofs": ["z"]} for i in range(1, n + 1)]
    elements = [{"name": "k1", "body_i": "ground", "point_i": [0, 0, 0.5], "body_j": "m1",
                 "axis": [0, 0, 1], "k": k, "c": c}]
    elements += [{"name": f"k{i}", "body_i": f"m{i - 1}", "point_i": [0, 0, i - 0.5],
                  "body_j": f"m{i}", "axis": [0, 0, 1], "k": k, "c": c}
                 for i in range(2, n + 1)]
    return {"format": "railrig/1", "name": f"chain-{n}", "bodies": bodies, "elements": elements,
            "inputs": [{"name": "F_end", "type": "force", "body": f"m{n}",
                        "point": [0, 0, float(n)], "direction": [0, 0, 1]}],
            "outputs": [{"name": "z_end", "type": "displacement", "body": f"m{n}",
                         "point": [0, 0, float(n)], "direction": [0, 0, 1]}]}


REPEAT = 1


def timed(fn):
    """``(result, seconds)``, the best of ``REPEAT`` runs (the machine is shared: the minimum
    is the least disturbed); a routine that breaks down (overflow, no convergence) gives -1."""
    best = np.inf
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                out = fn()
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as err:
            print(f"  ({type(err).__name__}: {err})")
            return -1, time.perf_counter() - t0
        best = min(best, time.perf_counter() - t0)
    return out, best


def run_case(doc: dict, exact: int) -> list[tuple[str, int, float]]:
    model = railrig.model_from_dict(doc)
    sys = railrig.state_space(model)
    n = sys.n_states
    print(f"\n{doc['name']}: {n} states, exact controllable dimension {exact}")
    rows = []
    res, t = timed(lambda: structure_analysis(sys))
    rows.append(("railrig structure_analysis (modal/PBH)", res.controllable_dimension, t))
    nc, t = timed(lambda: controllable_subspace(sys.A, sys.B)[0])
    rows.append(("railrig orthogonal staircase", nc, t))
    r, t = timed(lambda: int(np.linalg.matrix_rank(control.ctrb(sys.A, sys.B))))
    rows.append(("python-control ctrb + matrix_rank", r, t))

    def slicot():
        Ab, (s, _) = sla.matrix_balance(sys.A, permute=False, separate=True)
        Bb = sys.B / s[:, None]
        return int(slycot.ab01nd(n, sys.B.shape[1], Ab, Bb)[2])

    r, t = timed(slicot)
    rows.append(("slycot ab01nd staircase (balanced)", r, t))

    def gram_rank():
        W = np.asarray(control.gram(control.ss(sys.A, sys.B, sys.C, sys.D), "c"))
        return int(np.linalg.matrix_rank(W))

    r, t = timed(gram_rank)
    rows.append(("python-control gram + matrix_rank", r, t))
    t_rr = rows[0][2]
    print(f"  {'routine':42} {'n_c':>5}  {'verdict':8} {'time [s]':>9}  {'vs railrig':>10}")
    for name, value, t in rows:
        ok = "right" if value == exact else ("FAILED" if value < 0 else "WRONG")
        print(f"  {name:42} {value:5d}  {ok:8} {t:9.3f}  {t / t_rr:10.2f}")
    if res.uncontrollable_modes:
        print(f"  railrig verdict: {len(res.uncontrollable_modes)} uncontrollable modes, e.g. "
              + ", ".join(f"{m.number} ({m.natural_frequency_hz:.3f} Hz)"
                          for m in res.uncontrollable_modes[:3]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--branch", type=int, default=125,
                    help="masses per branch of the star (states = 2 (1 + 2 branch))")
    ap.add_argument("--repeat", type=int, default=1,
                    help="time each routine this many times and report the fastest")
    ap.add_argument("--threads", type=int, default=1,
                    help="BLAS threads for every routine (0: the library default); railrig's "
                         "structure_analysis always uses one")
    args = ap.parse_args()
    global REPEAT
    REPEAT = max(1, args.repeat)
    nb = args.branch
    if args.threads > 0:
        from threadpoolctl import threadpool_limits

        limit = threadpool_limits(limits=args.threads)
    else:
        import contextlib

        limit = contextlib.nullcontext()
    print(f"BLAS threads: {args.threads or 'library default'}; best of {REPEAT} run(s)")
    with limit:
        run_case(star_document(nb), 2 * (1 + nb))
        n_chain = 1 + 2 * nb
        run_case(chain_document(n_chain), 2 * n_chain)


if __name__ == "__main__":
    main()
