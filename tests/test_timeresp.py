"""Tests of railrig.analysis.timeresp: exact discretisation, simulation, streaming, initial states.

References: closed-form step/impulse/ramp responses of the damped single-DOF oscillator
(Inman, Engineering Vibration, 4th ed., 2014, §3.2–3.3: ``h(t) = e^{−ζω t} sin(ω_d t)/(m ω_d)``);
``scipy.signal.cont2discrete`` (zoh, foh) and ``scipy.signal.lsim`` (interp=True: linear
interpolation of the input, i.e. FOH) and python-control's ``forced_response`` as oracles.
"""

from __future__ import annotations

import subprocess
import sys

import control
import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as sps

import gallery
import railrig
from oracles import extended_precision_foh
from railrig.analysis.signals import Chirp, Impulse, Ramp, Sampled, Sine, Step
from railrig.analysis.timeresp import (
    discretize,
    initial_condition,
    mode_initial_condition,
    simulate,
    simulate_stream,
)
from railrig.errors import InputError, LabelError

M, K, C = 100.0, 4.0e4, 200.0
WN = np.sqrt(K / M)
ZETA = C / (2 * np.sqrt(K * M))
WD = WN * np.sqrt(1 - ZETA ** 2)


def sdof():
    return railrig.state_space(railrig.model_from_dict(gallery.single_dof(M, K, C)))


def base():
    return railrig.state_space(railrig.model_from_dict(gallery.base_excited_dof(M, K, C)))


def chain():
    return railrig.state_space(railrig.model_from_dict(gallery.two_mass_chain(c1=300.0,
                                                                              c2=60.0)))


@pytest.mark.parametrize("method", ["zoh", "foh"])
def test_discretize_matches_scipy(method):
    sys_ = chain()
    dt = 0.004
    d = discretize(sys_, dt, method)
    Ad, Bd, Cd, Dd, _ = sps.cont2discrete((sys_.A, sys_.B, sys_.C, sys_.D), dt, method=method)
    ours = d.standard_form()
    # both are matrix exponentials of the same (small, well-scaled) block: rounding only
    for a, b in zip(ours, (Ad, Bd, Cd, Dd), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13 * np.abs(b).max())


def test_step_response_closed_form():
    t = np.linspace(0.0, 3.0, 3001)
    F0 = 250.0
    r = simulate(sdof(), t, {"F": Step(F0)})
    z = F0 / K * (1 - np.exp(-ZETA * WN * t) * (np.cos(WD * t)
                                                + ZETA / np.sqrt(1 - ZETA ** 2) * np.sin(WD * t)))
    # exact discretisation of a constant input: rounding only (relative to F0/k)
    np.testing.assert_allclose(r["z"], z, rtol=0, atol=1e-12 * F0 / K * 10)
    assert r.data["z"].attrs["units"] == "m"
    assert r.data.coords["time"].attrs["units"] == "s"


def test_impulse_response_closed_form():
    t = np.linspace(0.0, 2.0, 2001)
    area = 3.0  # N s
    r = simulate(sdof(), t, {"F": Impulse(area, 0.5)})
    tau = t - 0.5
    z = np.where(tau >= 0, area * np.exp(-ZETA * WN * tau) * np.sin(WD * tau) / (M * WD), 0.0)
    np.testing.assert_allclose(r["z"], z, rtol=0, atol=1e-12 * np.abs(z).max() * 10)


def test_impulse_off_grid_is_an_error():
    with pytest.raises(InputError, match="impulse at t = 0.0005 s is not a sample instant"):
        simulate(sdof(), np.linspace(0, 1, 101), {"F": Impulse(1.0, 0.0005)})


def test_ramp_damper_force_on_moving_base_uses_rate():
    """Base ramp u = v t: relative motion w = z − u obeys m w'' + c w' + k w = 0 with w(0) = 0,
    w'(0) = −v, so w = −(v/ω_d) e^{−ζω t} sin ω_d t; the spring-damper force is k w + c w'."""
    v = 0.02  # m/s
    t = np.linspace(0.0, 2.0, 4001)
    r = simulate(base(), t, {"u": Ramp(v)})
    e = np.exp(-ZETA * WN * t)
    w = -(v / WD) * e * np.sin(WD * t)
    wdot = -v * e * (np.cos(WD * t) - ZETA * WN / WD * np.sin(WD * t))
    # FOH is exact for a ramp; rounding relative to the largest value
    np.testing.assert_allclose(r["defl_rate"], wdot, rtol=0, atol=1e-11 * v)
    force = K * w + C * wdot
    np.testing.assert_allclose(r["f_spring"], force, rtol=0, atol=1e-11 * np.abs(force).max())
    # the same ramp as plain samples: rate from the central difference, exact for a ramp
    # except at t = 0 where the one-sided difference sees the kink (v/2 there)
    r2 = simulate(base(), t, {"u": v * t})
    np.testing.assert_allclose(r2["defl_rate"][1:], wdot[1:], rtol=0, atol=1e-11 * v)


@pytest.mark.parametrize("method", ["foh", "zoh"])
def test_sine_against_lsim_and_python_control(method):
    sys_ = chain()
    t = np.arange(0.0, 4.0, 0.002)
    sig = Sine(3.0, 100.0, 0.3)
    r = simulate(sys_, t, {"F2": sig}, method=method)
    U = np.zeros((len(t), 2))
    U[:, 1] = sig(t)
    ours = np.column_stack([r["z1"], r["z2"]])
    scale = np.abs(ours).max(axis=0)
    if method == "foh":
        _, y, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U, t, interp=True)
        # lsim's FOH is exact too: agreement to rounding of 2000 recursion steps
        np.testing.assert_allclose(ours, y, rtol=0, atol=1e-10 * scale.max())
    ct = control.forced_response(control.ss(sys_.A, sys_.B, sys_.C, sys_.D), t, U.T)
    if method == "foh":  # python-control's forced_response interpolates linearly
        np.testing.assert_allclose(ours, ct.outputs.T, rtol=0, atol=1e-10 * scale.max())
    else:
        _, yz, _ = sps.dlsim(sps.cont2discrete((sys_.A, sys_.B, sys_.C, sys_.D), 0.002,
                                               "zoh")[:4] + (0.002,), U)
        np.testing.assert_allclose(ours, yz, rtol=0, atol=1e-10 * scale.max())


def test_sine_steady_state_matches_frf():
    from railrig.analysis.frequency import frequency_response

    sys_ = chain()
    f = 2.5
    t = np.arange(0.0, 60.0, 0.002)
    r = simulate(sys_, t, {"F1": Sine(f, 50.0)})
    H = frequency_response(sys_, [f]).values[:, 0, 0]
    # FOH joins the samples by straight lines: the triangle hold passes the fundamental with
    # the gain sinc²(ωh/2) (Oppenheim & Schafer, Discrete-Time Signal Processing, 3rd ed.,
    # §4.6); the aliases near 1/h are attenuated by |H| to < 1e-9 of the peak here.
    wh2 = np.pi * f * 0.002
    H = H * (np.sin(wh2) / wh2) ** 2
    tail = t > 55.0
    # after ≥ 20 time constants of the slowest mode the transient is below 1e-8 of the peak
    for k, o in enumerate(("z1", "z2")):
        yss = 50.0 * np.imag(H[k] * np.exp(2j * np.pi * f * t[tail]))
        np.testing.assert_allclose(r[o][tail], yss, rtol=0, atol=1e-6 * np.abs(yss).max())


def test_chirp_and_arrays_and_csv_equivalent(tmp_path):
    sys_ = chain()
    t = np.arange(0.0, 2.0, 0.001)
    sig = Chirp(0.5, 20.0, 2.0, 80.0, "log")
    r1 = simulate(sys_, t, {"F1": sig})
    r2 = simulate(sys_, t, {"F1": sig(t)})
    path = tmp_path / "u.csv"
    path.write_text("time,F1\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(t, sig(t),
                                                                             strict=True)))
    from railrig.analysis.signals import from_csv

    r3 = simulate(sys_, t, {"F1": from_csv(path)["F1"]})
    # same samples, same FOH interpolation: identical to rounding
    np.testing.assert_allclose(r2["z1"], r1["z1"], rtol=0, atol=1e-14)
    np.testing.assert_allclose(r3["z2"], r1["z2"], rtol=0, atol=1e-14)


def test_streaming_equals_whole_record_and_states():
    sys_ = chain()
    n = 5500
    dt = 0.001
    sig = Sine(4.0, 10.0) + Step(5.0, 1.0)
    whole = simulate(sys_, np.arange(n) * dt, {"F1": sig, "F2": Impulse(0.2, 2.0)})
    parts = list(simulate_stream(sys_, dt, n, {"F1": sig, "F2": Impulse(0.2, 2.0)},
                                 chunk=1000))
    assert len(parts) == 6
    z1 = np.concatenate([p["z1"].values for p in parts])
    # chunking only splits the same recursion: identical to rounding
    np.testing.assert_allclose(z1, whole["z1"], rtol=0, atol=1e-15 * np.abs(z1).max() + 1e-18)
    dense = simulate(sys_, np.arange(n) * dt, {"F1": sig, "F2": Impulse(0.2, 2.0)},
                     states=True)
    assert dense.states.dims == ("time", "state")
    # dense state recursion vs modal recursion: two exact routes, rounding only
    np.testing.assert_allclose(dense["z1"], whole["z1"], rtol=0, atol=1e-11 * np.abs(z1).max())
    np.testing.assert_allclose(dense.states.sel(state="m1.z").values, dense["z1"], atol=1e-15)


def test_start_in_mode():
    sys_ = chain()
    modal = railrig.modal_analysis(sys_)
    md = modal.modes[1]
    x0 = mode_initial_condition(modal, md.number, amplitude=0.01)
    t = np.linspace(0.0, 2.0, 1001)
    r = simulate(sys_, t, x0=x0, states=True)
    v = modal.right[:, md.index]
    k = int(np.argmax(np.abs(v[:2])))
    c = 0.01 / v[k]
    X = np.real(c * v[None, :] * np.exp(md.eigenvalue * t)[:, None])
    # the free response of a single mode, exactly (rounding relative to the amplitude)
    np.testing.assert_allclose(r.states.values, X, rtol=0, atol=1e-12)
    assert np.max(np.abs(x0[:2])) == pytest.approx(0.01, rel=1e-12)


def test_initial_condition_by_label():
    sys_ = sdof()
    x0 = initial_condition(sys_, {"mass.z": 0.002})
    t = np.linspace(0, 1, 501)
    r = simulate(sys_, t, x0=x0)
    z = 0.002 * np.exp(-ZETA * WN * t) * (np.cos(WD * t) + ZETA / np.sqrt(1 - ZETA ** 2)
                                          * np.sin(WD * t))
    np.testing.assert_allclose(r["z"], z, rtol=0, atol=1e-15)
    with pytest.raises(LabelError, match="unknown state 'mass.y'"):
        initial_condition(sys_, {"mass.y": 1.0})


def test_coach_on_stand_against_lsim():
    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    t = np.arange(0.0, 3.0, 0.001)
    sig = Chirp(0.5, 25.0, 3.0, 0.005)
    r = simulate(sys_, t, {"rig_z_2R": sig})
    U = np.zeros((len(t), len(sys_.inputs)))
    U[:, sys_.inputs.index("rig_z_2R")] = sig(t)
    _, y, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U, t, interp=True)
    ours = np.column_stack([r[o] for o in sys_.outputs])
    scale = np.abs(y).max(axis=0)
    err = np.abs(ours - y).max(axis=0) / scale
    # the coach's A is ill-scaled (‖A‖₁ ≈ 9e6, a rigid-body Jordan pair): the wheelset
    # accelerations differ by up to ~1e-7 of their peak between the two exact routes
    # (measured 5e-8), all other outputs by < 1e-9
    assert err.max() < 1e-6
    assert np.median(err) < 1e-9


def test_bad_arguments():
    with pytest.raises(InputError, match="uniformly spaced"):
        simulate(sdof(), [0.0, 0.1, 0.3], {"F": Step()})
    with pytest.raises(LabelError, match="unknown input 'G'; expected one of 'F'"):
        simulate(sdof(), np.linspace(0, 1, 11), {"G": Step()})
    with pytest.raises(InputError, match="samples must match the time grid"):
        simulate(sdof(), np.linspace(0, 1, 11), {"F": np.ones(5)})
    with pytest.raises(InputError, match="method must be 'zoh' or 'foh'"):
        discretize(sdof(), 0.1, "tustin")
    assert isinstance(Sampled(np.array([0.0, 1.0]), np.array([0.0, 1.0])), Sampled)


def test_cli_simulate(tmp_path):
    png = tmp_path / "sim.png"
    out = tmp_path / "sim.csv"
    cmd = [sys.executable, "-m", "railrig.cli", "simulate", "coach-on-stand", "--input",
           "rig_z_1L=sine:f=2,amplitude=0.01", "--duration", "1", "--dt", "0.01", "--output",
           "a_floor_mid_z", "--plot", str(png), "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert res.returncode == 0, res.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == "time,a_floor_mid_z" and len(lines) == 102
    assert png.read_bytes()[:4] == b"\x89PNG"
    nc = tmp_path / "sim.nc"
    res = subprocess.run(cmd[:-4] + ["--format", "netcdf", "-o", str(nc)], capture_output=True,
                         text=True, check=False)
    assert res.returncode == 0, res.stderr
    import xarray as xr

    with xr.open_dataset(nc, engine="h5netcdf") as ds:
        assert ds["a_floor_mid_z"].attrs["units"] == "m/s^2"
    bad = subprocess.run(cmd[:6] + ["rig_z_9=step", "--duration", "1", "--dt", "0.1"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "unknown input 'rig_z_9'" in bad.stderr
    bad = subprocess.run(cmd[:6] + ["rig_z_1L=sine:amplitude=1", "--duration", "1", "--dt",
                                    "0.1"], capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "a sine needs f=FREQUENCY" in bad.stderr


@pytest.mark.parametrize("kappa_limit", [1.0e4, 100.0])
def test_split_block_in_step_with_modes(monkeypatch, kappa_limit):
    """The block of ill-conditioned eigenvalues split off from the diagonal recursion must be
    sampled at the same instants as the modes.  With the default limit the coach's block is
    its rigid-body Jordan pair (q = 2, slow, so a one-sample lag hid at ~1e-10); a limit of 100
    also moves two lightly damped pairs into it (q = 6), where a lag of one 1 ms step is an
    error of several per cent.  Against lsim over 4 s with all eight actuators driven."""
    from railrig.analysis import timeresp as tr

    monkeypatch.setattr(tr.ModalRecursion, "KAPPA_LIMIT", kappa_limit)
    sys_ = railrig.state_space(railrig.load_model("coach-on-stand"))
    rec = tr.ModalRecursion(sys_, 1e-3, "foh", list(range(len(sys_.outputs))))
    assert rec.ok and rec.q == (2 if kappa_limit > 1e3 else 6)
    t = np.arange(0.0, 4.0, 0.001)
    U = np.column_stack([1e-3 * np.sin(2 * np.pi * (1.0 + 0.7 * j) * t) for j in range(8)])
    r = simulate(sys_, t, {name: U[:, j] for j, name in enumerate(sys_.inputs)})
    _, y, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U, t, interp=True)
    ours = np.column_stack([r[o] for o in sys_.outputs])
    peak = np.abs(y).max(axis=0)
    live = peak > 1e-12 * peak.max()       # lateral outputs are not excited (zero)
    err = np.abs(ours - y).max(axis=0)[live] / peak[live]
    # both exact for FOH inputs; measured ≤ 5e-11 for both limits (was 3e-2 for q = 6);
    # 1e-8 leaves room for the stiff wheelset contact (see the test above)
    assert err.max() < 1e-8


def test_free_bodies_three_rigid_pairs_against_lsim():
    """Two bodies free in x, y and z, joined by spring–dampers: three rigid-body Jordan
    pairs (q = 6) in the split-off block; step forces on all three axes against lsim."""
    sys_ = railrig.state_space(railrig.model_from_dict(gallery.free_pair_axes("xyz")))
    t = np.arange(0.0, 2.0, 0.001)
    forces = {f"F{d}": Step(100.0 * (k + 1)) for k, d in enumerate("xyz")}
    r = simulate(sys_, t, forces)
    U = np.column_stack([forces[name](t) if name in forces else np.zeros_like(t)
                         for name in sys_.inputs])
    _, y, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), U, t, interp=True)
    ours = np.column_stack([r[o] for o in sys_.outputs])
    err = np.abs(ours - y).max(axis=0) / np.abs(y).max(axis=0)
    # displacements grow like t²: a lag of one step would show as ~2h/t = 1e-3
    assert err.max() < 1e-9


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18,
                    reason="needs an extended-precision numpy.longdouble (x86-64)")
def test_hydraulic_stand_against_extended_precision_reference():
    """The servo-hydraulic stand (128 states, |A| up to 4e12, a rigid-body Jordan pair):
    simulate against an extended-precision recursion.  (scipy.signal.lsim on the unbalanced
    matrices differs from this reference by 2e-5 of the peak; railrig differed by 1.2e-9
    before its modal basis was refined with an extended-precision residual.)"""
    sys_ = railrig.state_space(railrig.load_model("coach-hydraulic-stand"))
    t = np.arange(0.0, 1.5, 0.001)
    rng = np.random.default_rng(3)
    U = np.column_stack([np.sin(2 * np.pi * (0.5 + 10 * rng.random()) * t + rng.random())
                         for _ in sys_.inputs])
    ref = extended_precision_foh(sys_, U, 1e-3)
    r = simulate(sys_, t, {name: U[:, j] for j, name in enumerate(sys_.inputs)})
    ours = np.column_stack([r[o] for o in sys_.outputs])
    units = list(sys_.output_units)
    peak = np.abs(ref).max(axis=0)
    for u in set(units):
        cols = [k for k, v in enumerate(units) if v == u]
        err = np.abs(ours[:, cols] - ref[:, cols]).max() / peak[cols].max()
        # the modal route's rounding after the refined basis: the recursion's float64
        # arithmetic, n ε ≈ 3e-14 per mode sum times the few-hundred condition of the
        # modes; measured ≤ 8.4e-12 (Haswell and Prescott kernels), 1e-10 keeps 12x
        assert err < 1e-10, u
    live = peak > 1e-12 * peak.max()
    own = np.abs(ours - ref).max(axis=0)[live] / peak[live]
    # per output, relative to its own peak: the goal of 1e-9 for every output; measured
    # 1.3e-11 on the longitudinal floor acceleration (1/300 of the largest acceleration;
    # 1.2e-9 without the refinement step, so this fails without it), a 75x margin; the
    # median, rounding level, measured 9e-13
    assert own.max() < 1e-9
    assert np.median(own) < 1e-11


def test_small_output_keeps_the_mode_it_sees():
    """Two uncoupled modes, one seen by an output 1e15 times larger than the other: the
    pruning of invisible modes is per output, so the small output keeps its mode (a
    threshold relative to the largest output over all of them dropped it)."""
    from railrig.equations.statespace import StateSpace

    A = np.array([[0.0, 1.0, 0, 0], [-100.0, -2.0, 0, 0], [0, 0, 0.0, 1.0],
                  [0, 0, -400.0, -4.0]])
    B = np.array([[0.0], [1.0], [0.0], [1.0]])
    C = np.array([[1e15, 0, 0, 0], [0, 0, 1.0, 0]])
    sys_ = StateSpace(A, B, C, np.zeros((2, 1)), ("x1", "v1", "x2", "v2"), ("F",),
                      ("big", "small"), output_units=("m", "m"), input_units=("N",))
    t = np.arange(0.0, 2.0, 0.001)
    u = np.sin(2 * np.pi * 3.0 * t)
    r = simulate(sys_, t, {"F": u})
    _, y, _ = sps.lsim((A, B, C, np.zeros((2, 1))), u, t, interp=True)
    for k, name in enumerate(("big", "small")):
        # two well-conditioned, decoupled modes: both routes exact for FOH inputs, rounding
        # ~1e-14 of each output's peak; 1e-10 leaves a wide margin (the dropped mode gave 1)
        assert np.abs(r[name] - y[:, k]).max() < 1e-10 * np.abs(y[:, k]).max()


@pytest.mark.parametrize("name", ["coach-on-stand", "coach-hydraulic-stand"])
def test_output_thread_gives_the_same_record(monkeypatch, name):
    """The output stage in a second thread (two chunks in flight) and inline: the same
    operations on the same operands, so the records must be identical bit for bit, over
    several chunks (40 000 samples, chunks of 4 096) with D feed-through and the split-off
    rigid-body block."""
    import railrig.analysis.timeresp as tr

    sys_ = railrig.state_space(railrig.load_model(name))
    t = np.arange(40_000) * 1e-3
    rng = np.random.default_rng(5)
    inputs = {n: np.sin(2 * np.pi * (0.5 + 10 * rng.random()) * t + rng.random())
              for n in sys_.inputs}
    monkeypatch.setattr(tr, "OUTPUT_THREAD", True)
    threaded = simulate(sys_, t, inputs)
    monkeypatch.setattr(tr, "OUTPUT_THREAD", False)
    inline = simulate(sys_, t, inputs)
    for o in sys_.outputs:
        assert np.array_equal(threaded[o], inline[o]), o


def test_free_response_of_modes_no_input_reaches():
    """x0 starts modes that no input reaches, seen by outputs that also see driven modes: the
    modal route used to prune those modes by the inputs' bound alone and returned zero for
    their free response.  Reference: ``C expm(A t) x0`` (scipy.linalg.expm) at a few instants,
    to 1e-9 of each output's peak (the route's exact discretisation is accurate to ~1e-12;
    expm's own error is a few eps times ‖A t‖)."""
    from railrig.equations.statespace import StateSpace

    rng = np.random.default_rng(11)
    n1, n2 = 12, 10
    blocks = []
    for k in (n1, n2):
        X = rng.standard_normal((k, k))
        blocks.append(X - (np.abs(np.linalg.eigvals(X)).max() + 1.0) * np.eye(k))
    A = sla.block_diag(*blocks)
    B = np.zeros((n1 + n2, 1))
    B[:n1, 0] = rng.standard_normal(n1)                  # the input reaches block 1 only
    C = rng.standard_normal((2, n1 + n2))                # both outputs see both blocks
    sys_ = StateSpace(A, B, C, np.zeros((2, 1)), tuple(f"x{i}" for i in range(n1 + n2)),
                      ("u",), ("y0", "y1"))
    x0 = np.zeros(n1 + n2)
    x0[n1:] = rng.standard_normal(n2)                    # block 2 started away from rest
    t = np.arange(1001) * 1e-3
    res = simulate(sys_, t, None, x0=x0)
    y = np.stack([res.data["y0"].values, res.data["y1"].values])
    at = [0, 10, 100, 500, 1000]
    ref = np.stack([C @ sla.expm(A * t[k]) @ x0 for k in at], axis=1)
    peak = np.abs(ref).max(axis=1, keepdims=True)
    assert np.max(np.abs(y[:, at] - ref) / peak) < 1e-9


def _stable_and_unstable_oscillator(coupling):
    """Two uncoupled oscillators, one decaying (2 Hz, ζ = 0.05) and one growing (1 Hz, ζ =
    −0.15: Re λ = +0.94 1/s), the input reaching the second only through ``coupling``, one
    output seeing both displacements."""
    from railrig.equations.statespace import StateSpace

    def block(f, zeta):
        w = 2 * np.pi * f
        return np.array([[0.0, 1.0], [-w * w, -2.0 * zeta * w]])

    A = sla.block_diag(block(2.0, 0.05), block(1.0, -0.15))
    B = np.array([[0.0], [1.0], [0.0], [coupling]])
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    return StateSpace(A, B, C, np.zeros((1, 1)), ("x1", "v1", "x2", "v2"), ("u",), ("y",))


def test_weakly_driven_unstable_mode_is_kept_and_warned_about():
    """A growing mode reached by the input at 1e-15 of the decaying one: by the decay bound
    ``|w b| |c v| / |Re λ|`` the modal route pruned it as rounding, but over 40 s it grows by
    e^37.7 and dominates the output (1e-15 × 2e16).  The bound of a growing mode is its
    response over the record, ``expm1(Re λ T)/Re λ``; the route keeps the mode, matches
    scipy.signal.lsim (linear interpolation of the input: the same first-order hold) to 1e-9
    of the output's peak (measured 3e-14), and warns that the system is unstable."""
    from railrig.analysis.timeresp import GrowthWarning

    sys_ = _stable_and_unstable_oscillator(1e-15)
    t = np.arange(4001) * 0.01
    u = np.sin(2 * np.pi * 0.7 * t)
    with pytest.warns(GrowthWarning, match=r"Re λ = 0\.94"):
        res = simulate(sys_, t, {"u": u})
    y = res.data["y"].values
    _, ref, _ = sps.lsim((sys_.A, sys_.B, sys_.C, sys_.D), u, t)
    peak = np.abs(ref).max()
    _, alone, _ = sps.lsim((sys_.A, sys_.B * [[1], [1], [0], [0]], sys_.C, sys_.D), u, t)
    assert peak > 50 * np.abs(alone).max()   # the growing mode dominates: a real test
    assert np.max(np.abs(y - ref)) < 1e-9 * peak
    # a stable system says nothing (warnings are errors in this suite)
    stable = _stable_and_unstable_oscillator(1e-15)
    stable.A[3, 3] = -stable.A[3, 3]
    simulate(stable, t, {"u": u})
