"""Tests of railrig.diagnosis.sweep: case generators, serial and distributed runs, resume,
failures."""

from __future__ import annotations

import functools
import os
import pickle
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import railrig
from dask_cluster import HERE, _env, dask_cluster, first_frequencies  # noqa: F401
from railrig.diagnosis import sweep
from railrig.errors import InputError

DAMPER = "elements.secondary_1L.c[2]"
MASS = "bodies.carbody.mass"


@pytest.fixture(scope="module")
def coach():
    return railrig.load_model("coach-on-stand")


@pytest.fixture(scope="module")
def wheelset():
    return railrig.load_model("wheelset")


# ------------------------------------------------------------------ case generators
def test_grid_is_full_factorial_last_path_fastest():
    cases = sweep.grid({"a.b.c": [1, 2, 3], "d.e.f": [10, 20]})
    assert len(cases) == 6
    assert cases[0] == {"a.b.c": 1.0, "d.e.f": 10.0}
    assert cases[1] == {"a.b.c": 1.0, "d.e.f": 20.0}
    assert cases[-1] == {"a.b.c": 3.0, "d.e.f": 20.0}


def test_latin_hypercube_puts_one_sample_in_each_stratum():
    n = 50
    cases = sweep.latin_hypercube({DAMPER: (0.2, 1.2), MASS: (2.0e4, 4.0e4)}, n, seed=3)
    for path, (lo, hi) in ((DAMPER, (0.2, 1.2)), (MASS, (2.0e4, 4.0e4))):
        x = np.array([c[path] for c in cases])
        strata = np.floor((x - lo) / (hi - lo) * n).astype(int)
        assert sorted(strata) == list(range(n))  # the defining property of a Latin hypercube
    again = sweep.latin_hypercube({DAMPER: (0.2, 1.2), MASS: (2.0e4, 4.0e4)}, n, seed=3)
    assert again == cases


def test_monte_carlo_is_seeded_and_inside_the_box():
    a = sweep.monte_carlo({DAMPER: (1e3, 1e5)}, 200, seed=1, log=True)
    b = sweep.monte_carlo({DAMPER: (1e3, 1e5)}, 200, seed=1, log=True)
    c = sweep.monte_carlo({DAMPER: (1e3, 1e5)}, 200, seed=2, log=True)
    x = np.array([v[DAMPER] for v in a])
    assert a == b and a != c
    assert np.all((x >= 1e3) & (x <= 1e5))
    # uniform in log10: the mean of log10 x is 4 within 4 standard errors (sd 2/sqrt(12))
    assert abs(np.mean(np.log10(x)) - 4.0) < 4 * (2 / np.sqrt(12)) / np.sqrt(200)


@pytest.mark.parametrize("bounds, match", [
    ({}, "at least one parameter"),
    ({DAMPER: (2.0, 1.0)}, r"expected \(low, high\) with low < high"),
])
def test_bad_bounds_are_named(bounds, match):
    with pytest.raises(InputError, match=match):
        sweep.latin_hypercube(bounds, 4)


# ------------------------------------------------------------------ serial runs
def test_model_survives_pickling(coach):
    assert pickle.loads(pickle.dumps(coach)) == coach


def test_batched_modal_summary_matches_modal_analysis(coach):
    cases = sweep.grid({DAMPER: [0.25, 1.0], MASS: [0.9, 1.2]})
    res = sweep.run_sweep(coach, cases, sweep.modal_summary(6), mode="factor",
                          scheduler="serial", chunk_size=3, progress=False)
    assert res.n_failed == 0 and res.n_cases == 4
    freq = res.column("frequency_hz")
    zeta = res.column("damping_ratio")
    for i, case in enumerate(cases):
        model = coach.scaled(DAMPER, case[DAMPER]).scaled(MASS, case[MASS])
        modes = sorted(railrig.modal_analysis(model).modes, key=lambda m: m.natural_frequency_hz)
        ref_f = [m.natural_frequency_hz for m in modes[:6]]
        ref_z = [m.damping_ratio for m in modes[:6]]
        # two eigen-solver routes (eigvals of a stack vs modal_analysis' eig with vectors) agree
        # to a few hundred ulps of the largest eigenvalue; 1e-8 leaves a wide margin
        np.testing.assert_allclose(freq[i], ref_f, rtol=1e-8)
        np.testing.assert_allclose(zeta[i], ref_z, rtol=1e-7, atol=1e-10)


def test_modal_summary_leaves_the_rigid_body_pair_out_of_stability(coach):
    # the coach on its stand rolls freely about x (one rigid-body mode, a Jordan pair of zero
    # eigenvalues computed as ±√(eps ‖A‖) ~ 1e-6 1/s, whose real part has either sign): the
    # summary must not read it as instability
    cases = sweep.latin_hypercube({DAMPER: (0.2, 1.2), MASS: (0.8, 1.3)}, 12, seed=11)
    res = sweep.run_sweep(coach, cases, sweep.modal_summary(6), mode="factor",
                          scheduler="serial", chunk_size=4, progress=False)
    assert res.n_failed == 0
    assert list(res.column("n_zero")) == [2] * len(cases)
    assert list(res.column("stable")) == [1] * len(cases)
    maxre = res.column("max_real_part")
    for i, case in enumerate(cases):
        model = coach.scaled(DAMPER, case[DAMPER]).scaled(MASS, case[MASS])
        lam = np.linalg.eigvals(railrig.state_space(model).A)
        # independent route: numpy's eigenvalues without the two smallest in modulus (the
        # rigid-body pair is ~1e-6 1/s, the next eigenvalue ~3 1/s: a gap of six decades)
        rest = lam[np.argsort(np.abs(lam))[2:]]
        assert np.abs(lam[np.argsort(np.abs(lam))[1]]) < 1e-3 < np.abs(rest).min()
        # the same eigenvalues from two eig calls differ by a few ulps of ‖A‖ (~1e3 1/s):
        # 1e-9 1/s is a wide margin above that and far below the least-damped |Re λ|
        assert abs(maxre[i] - rest.real.max()) < 1e-9
        assert maxre[i] < 0


def test_failed_cases_are_recorded_not_fatal(wheelset):
    cases = [{"bodies.wheelset.mass": 1500.0}, {"elements.nothere.k": 1.0},
             {"bodies.wheelset.mass": 2000.0}, {"bodies.wheelset.mass": -5.0}]
    res = sweep.run_sweep(wheelset, cases, first_frequencies, scheduler="serial",
                          chunk_size=2, progress=False)
    assert list(res.table["status"]) == ["ok", "failed", "ok", "failed"]
    assert res.n_failed == 2
    assert res.table["error"][1].startswith("LabelError: unknown element 'nothere'")
    assert res.table["error"][3].startswith("ModelError: ")
    assert "mass: must be > 0 kg (got -5)" in res.table["error"][3]
    f1 = res.column("f1")
    assert np.isnan(f1[1])
    # a heavier wheelset on the same springs is lower in frequency: f ∝ 1/sqrt(m)
    np.testing.assert_allclose(f1[2] / f1[0], np.sqrt(1500.0 / 2000.0), rtol=1e-9)


def test_partial_run_resumes_from_the_store(tmp_path, wheelset):
    cases = sweep.grid({"bodies.wheelset.mass": np.linspace(1500, 2200, 7)})
    store = tmp_path / "s"
    part = sweep.run_sweep(wheelset, cases, first_frequencies, store=store, chunk_size=2,
                           scheduler="serial", progress=False, max_chunks=2)
    assert part.chunks_computed == (0, 1) and len(part.table) == 4
    files = {p.name: p.read_bytes() for p in store.glob("chunk-*.parquet")}
    full = sweep.run_sweep(wheelset, cases, first_frequencies, store=store, chunk_size=2,
                           scheduler="serial", progress=False)
    assert full.chunks_reused == (0, 1) and full.chunks_computed == (2, 3)
    assert list(full.table["case"]) == list(range(7))
    for name, data in files.items():  # finished chunks were not rewritten
        assert (store / name).read_bytes() == data
    back = sweep.read_sweep(store)
    assert back.table.equals(full.table)


def test_a_store_is_never_mixed_with_another_sweep(tmp_path, wheelset):
    store = tmp_path / "s"
    sweep.run_sweep(wheelset, [{"bodies.wheelset.mass": 1500.0}], first_frequencies,
                    store=store, scheduler="serial", progress=False)
    with pytest.raises(InputError, match="holds a different sweep"):
        sweep.run_sweep(wheelset, [{"bodies.wheelset.mass": 1600.0}], first_frequencies,
                        store=store, scheduler="serial", progress=False)


def test_bad_scheduler_address_is_named(wheelset):
    with pytest.raises(InputError, match="expected 'serial' or an address"):
        sweep.run_sweep(wheelset, [{"bodies.wheelset.mass": 1500.0}], first_frequencies,
                        scheduler="localhost:1", progress=False)


# ------------------------------------------------------------------ distributed runs
@pytest.mark.dask
def test_distributed_sweep_equals_serial(dask_cluster, coach, tmp_path):  # noqa: F811
    cases = sweep.latin_hypercube({DAMPER: (0.2, 1.0), MASS: (0.8, 1.3)}, 24, seed=5)
    cases.append({"elements.nothere.k": 1.0})
    serial = sweep.run_sweep(coach, cases, sweep.modal_summary(), mode="factor",
                             scheduler="serial", chunk_size=5, progress=False)
    dist = sweep.run_sweep(coach, cases, sweep.modal_summary(), mode="factor",
                           scheduler=dask_cluster, chunk_size=5, store=tmp_path / "d",
                           progress=False)
    assert dist.chunks_computed == tuple(range(5))
    # same code, same LAPACK, same inputs: the results are bit for bit the same
    for col in ("frequency_hz", "damping_ratio", "min_damping_ratio", "max_real_part"):
        np.testing.assert_array_equal(serial.column(col), dist.column(col))
    assert list(dist.table["status"]) == list(serial.table["status"])
    assert list(dist.table["error"]) == list(serial.table["error"])
    # plain (unbatched) analysis and a functools.partial travel to the workers as well
    plain = functools.partial(first_frequencies, n_modes=3)
    a = sweep.run_sweep(coach, cases[:6], plain, mode="factor", scheduler="serial",
                        progress=False, chunk_size=2)
    b = sweep.run_sweep(coach, cases[:6], plain, mode="factor", scheduler=dask_cluster,
                        progress=False, chunk_size=2)
    np.testing.assert_array_equal(a.column("f"), b.column("f"))


@pytest.mark.dask
def test_back_to_back_sweeps_on_one_client_scatter_the_model_under_their_own_keys(
        dask_cluster, coach):  # noqa: F811
    """Two sweeps of the same model on one client: with the scatter's default content hash
    both got the same key, and the release of the first sweep's future could drop the model
    that the second sweep's tasks depend on ("lost dependencies", seen in 1 of 16
    back-to-back sweeps).  Each sweep must scatter under a key of its own."""
    from distributed import Client

    cases = sweep.latin_hypercube({DAMPER: (0.2, 1.0)}, 4, seed=3)
    keys = []
    with Client(dask_cluster) as client:
        scatter = client.scatter

        def spy(*args, **kwargs):
            out = scatter(*args, **kwargs)
            keys.extend(f.key for f in out)
            return out

        client.scatter = spy
        runs = [sweep.run_sweep(coach, cases, analysis, mode="factor", scheduler=client,
                                chunk_size=2, progress=False)
                for analysis in (sweep.modal_summary(), sweep.modal_summary(),
                                 sweep.modal_frequencies)]
    assert len(keys) == 3 and len(set(keys)) == 3
    for res in runs:
        assert list(res.table["status"]) == ["ok"] * len(cases)


@pytest.mark.dask
def test_interrupted_distributed_sweep_resumes_without_loss(dask_cluster, tmp_path):  # noqa: F811
    store = tmp_path / "store"
    script = textwrap.dedent(f"""
        import functools, numpy as np, railrig
        from railrig.diagnosis import sweep
        from dask_cluster import slow_total_mass
        if __name__ == "__main__":
            m = railrig.load_model("wheelset")
            cases = sweep.grid({{"bodies.wheelset.mass": np.linspace(1500, 2600, 12)}})
            f = functools.partial(slow_total_mass, delay_s=float(__import__("sys").argv[1]))
            sweep.run_sweep(m, cases, f, store={str(store)!r}, chunk_size=2,
                            scheduler={dask_cluster!r}, progress=False)
    """)
    path = tmp_path / "run.py"
    path.write_text(script)
    proc = subprocess.Popen([sys.executable, str(path), "1.0"], env=_env(), cwd=HERE)
    try:
        deadline = time.monotonic() + 120  # bounded: scheduler connect + two 2-s chunks
        while len(list(store.glob("chunk-*.parquet"))) < 2:
            assert time.monotonic() < deadline, "no chunk finished in time"
            assert proc.poll() is None, "the sweep ended before it could be interrupted"
            time.sleep(0.05)
        proc.kill()  # interrupt: the client dies with chunks still running
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    before = {p.name: p.read_bytes() for p in store.glob("chunk-*.parquet")}
    assert 2 <= len(before) < 6
    m = railrig.load_model("wheelset")
    cases = sweep.grid({"bodies.wheelset.mass": np.linspace(1500, 2600, 12)})
    from dask_cluster import slow_total_mass

    f = functools.partial(slow_total_mass, delay_s=1.0)
    resumed = sweep.run_sweep(m, cases, f, store=store, chunk_size=2, scheduler=dask_cluster,
                              progress=False)
    done_before = tuple(sorted(int(n[6:11]) for n in before))
    assert resumed.chunks_reused == done_before
    assert set(resumed.chunks_computed) == set(range(6)) - set(done_before)
    for name, data in before.items():  # nothing recomputed: the old files are untouched
        assert (store / name).read_bytes() == data
    assert list(resumed.table["case"]) == list(range(12))  # nothing lost, nothing doubled
    np.testing.assert_array_equal(resumed.column("mass"),
                                  [c["bodies.wheelset.mass"] for c in cases])
    assert os.path.exists(store / "manifest.json")


@pytest.mark.dask
@pytest.mark.slow
def test_default_local_cluster(wheelset):
    cases = sweep.grid({"bodies.wheelset.mass": [1500.0, 1800.0, 2100.0]})
    local = sweep.run_sweep(wheelset, cases, first_frequencies, n_workers=1, chunk_size=1,
                            progress=False)
    serial = sweep.run_sweep(wheelset, cases, first_frequencies, scheduler="serial",
                             progress=False)
    np.testing.assert_array_equal(local.column("f"), serial.column("f"))


def test_cli_sweep_writes_csv_and_rejects_bad_paths(tmp_path, capsys):
    from railrig.cli import main

    out = tmp_path / "s.csv"
    rc = main(["sweep", "wheelset", "--grid", "bodies.wheelset.mass=1500,2000", "--modes", "2",
               "--scheduler", "serial", "--no-progress", "--store", str(tmp_path / "st"),
               "-o", str(out)])
    assert rc == 0
    lines = out.read_text().splitlines()
    assert lines[0].startswith("case,bodies.wheelset.mass,status,f1_hz,zeta1,f2_hz,zeta2")
    assert len(lines) == 3
    assert "2 cases, 0 failed; chunks computed 1, reused 0" in capsys.readouterr().err
    rc = main(["sweep", "wheelset", "--grid", "bodies.nothere.mass=1,2", "--scheduler", "serial"])
    assert rc == 2
    assert "unknown body 'nothere'" in capsys.readouterr().err
