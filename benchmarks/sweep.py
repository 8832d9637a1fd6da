"""Sweep throughput: modal analyses of the coach on the stand, serial vs Dask.

Cases per second of a Latin-hypercube sweep over the secondary vertical damper and the carbody
mass of ``coach-on-stand`` (84 states), for

* ``modal_frequencies`` — one :func:`railrig.modal_analysis` per case (eigenvectors, energy
  labels), and
* ``modal_summary`` — the batched analysis: state matrices of a chunk stacked into a
  ``(k, 84, 84)`` array and one ``numpy.linalg.eigvals`` call,

run serially in this process and on an in-process Dask LocalCluster with 1, 2 and 4 worker
processes (one thread each; with 4 workers on a 2-core machine the processes share the cores,
so 4 workers can at best match 2).  The cluster start-up is timed separately (it is paid once per
session); the throughput is measured on a started cluster after a warm-up sweep of one chunk
per worker (and, serially, one chunk in this process).  The ratios are printed,
and whether the distributed results are identical to the serial ones.

Run: ``.venv/bin/python benchmarks/sweep.py [N_CASES]``.  The machine's load average is printed
with the numbers: on a shared machine the ratios mean little when it exceeds the core count.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

import railrig
from railrig.diagnosis import sweep


def main(n_cases: int = 240) -> None:
    from distributed import Client, LocalCluster

    model = railrig.load_model("coach-on-stand")
    cases = sweep.latin_hypercube({"elements.secondary_1L.c[2]": (0.2, 1.0),
                                   "bodies.carbody.mass": (0.8, 1.3)}, n_cases, seed=0)
    analyses = (("modal_frequencies", sweep.modal_frequencies),
                ("modal_summary (batched)", sweep.modal_summary()))
    print(f"coach-on-stand, {n_cases} cases, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}")
    rates: dict[tuple[str, str], float] = {}
    results: dict[tuple[str, str], np.ndarray] = {}
    for name, analysis in analyses:
        sweep.run_sweep(model, cases[:20], analysis, mode="factor", chunk_size=20,
                        scheduler="serial", progress=False)                    # warm-up
        res = sweep.run_sweep(model, cases, analysis, mode="factor", chunk_size=20,
                              scheduler="serial", progress=False)
        rates[(name, "serial")] = n_cases / res.elapsed_s
        results[(name, "serial")] = res.column("frequency_hz")
    for n_workers in (1, 2, 4):
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0")
        client = Client(cluster)
        client.run(lambda: __import__("railrig.diagnosis.sweep"))  # warm the imports on the workers
        print(f"  LocalCluster with {n_workers} worker(s) started in "
              f"{time.perf_counter() - t0:.1f} s")
        label = f"{n_workers} worker{'s' if n_workers > 1 else ''}"
        for name, analysis in analyses:
            # warm-up: one chunk per worker, so that every worker has loaded the model and
            # run the analysis once (first-call imports, caches) before the timed sweep
            sweep.run_sweep(model, cases[:20 * n_workers], analysis, mode="factor",
                            chunk_size=20, scheduler=client, progress=False)
            res = sweep.run_sweep(model, cases, analysis, mode="factor", chunk_size=20,
                                  scheduler=client, progress=False)
            rates[(name, label)] = n_cases / res.elapsed_s
            results[(name, label)] = res.column("frequency_hz")
        client.close()
        cluster.close()
    for name, _ in analyses:
        for label in ("serial", "1 worker", "2 workers", "4 workers"):
            print(f"  {name:24s} {label:10s} {rates[(name, label)]:8.1f} cases/s "
                  f"{rates[(name, label)] / 20:6.2f} tasks/s (one task: a chunk of 20 cases)")
        same = all(np.array_equal(results[(name, "serial")], results[(name, lb)],
                                  equal_nan=True)
                   for lb in ("1 worker", "2 workers", "4 workers"))
        print(f"  {name:24s} ratio 2 workers/serial "
              f"{rates[(name, '2 workers')] / rates[(name, 'serial')]:.2f}, "
              f"2 workers/1 worker {rates[(name, '2 workers')] / rates[(name, '1 worker')]:.2f}, "
              f"4 workers/1 worker {rates[(name, '4 workers')] / rates[(name, '1 worker')]:.2f};"
              f" distributed results identical to serial: {same}")
    r = rates[("modal_summary (batched)", "serial")] / rates[("modal_frequencies", "serial")]
    print(f"  batched eigenvalues / one modal_analysis per case (serial): {r:.2f}x")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 480)
