"""Benchmark: a 10⁴-DOF train (10 coaches with rigid-finite-element carbodies, bogies and
wheelsets; benchmarks/models.py) through railrig.analysis.largescale — the lowest 50 modes by ARPACK
shift-invert and the frequency response at 2 000 frequencies, with time and memory.

Accuracy: every returned eigenpair's backward error ``‖Z(λ)φ‖ / ((|λ|²‖M‖ + |λ|‖C‖ + ‖K‖)‖φ‖)``,
and the FRF against an independent sparse solve (SuperLU with its own ordering, against the
banded LU or modal truncation of the FRF) of the n × n dynamic stiffness at 5 frequencies; a
dense reference is out of reach at this size (one dense 10⁴ × 10⁴ complex solve is ~10¹³
operations, and the dense state-space route needs more memory than the limit reports).

Time response: a smooth force pulse through ``largescale.simulate`` (the modes above plus the
static residual) against Newmark's average-acceleration rule on the full sparse equations.

Run: ``.venv/bin/python benchmarks/largescale.py [--coaches 10 --segments 162]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from models import train_model

from railrig.analysis import largescale as ls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coaches", type=int, default=10)
    ap.add_argument("--segments", type=int, default=162)
    ap.add_argument("--modes", type=int, default=50)
    ap.add_argument("--frequencies", type=int, default=2000, help="0: time response only")
    ap.add_argument("--steps", type=int, default=12_000, help="time-response steps of 1 ms")
    ap.add_argument("--check-estimate", action="store_true",
                    help="only check the time-response error estimate on a 540-DOF train "
                         "against scipy.signal.lsim on its full state space")
    args = ap.parse_args()
    if args.check_estimate:
        check_estimate()
        return
    t0 = time.perf_counter()
    model = train_model(args.coaches, args.segments)
    eq = ls.second_order(model)
    t_build = time.perf_counter() - t0
    n = eq.n_dofs
    print(f"train of {args.coaches} coaches x {args.segments} carbody segments: {n} DOF "
          f"({2 * n} states), {len(eq.inputs)} inputs, {len(eq.outputs)} outputs; built and "
          f"assembled in {t_build:.2f} s; sparse M, C, K {eq.matrix_bytes() / 2**20:.1f} MiB")
    try:
        ls.check_dense_fits(2 * n)
        print(f"  a dense state-space route would need {ls.dense_bytes(2 * n) / 2**30:.1f} GiB "
              f"(limit {ls.memory_limit() / 2**30:.1f} GiB)")
    except Exception as err:  # noqa: BLE001 - the message is the point
        print(f"  dense route: {err}")
    modes = ls.lowest_modes(eq, args.modes)
    fn = modes.natural_frequency_hz
    print(f"  lowest {len(modes.eigenvalues)} eigenvalues in {modes.attrs['seconds']:.2f} s "
          f"({fn.min():.3f}–{fn.max():.3f} Hz), largest backward error "
          f"{modes.residuals.max():.1e}; memory {modes.attrs['memory_bytes'] / 2**20:.1f} MiB "
          f"(sparse matrices, LU of Z(σ) with {modes.attrs['lu_nonzeros']} non-zeros, "
          f"Arnoldi basis); process peak RSS {modes.attrs['peak_rss_bytes'] / 2**20:.0f} MiB")
    if args.frequencies == 0:                  # the time response only
        time_response(eq, modes, args.steps)
        return
    f = np.linspace(0.1, 60.0, args.frequencies)
    frf = ls.frequency_response(eq, f, modes=None)
    a = frf.attrs
    print(f"  FRF at {len(f)} frequencies 0.1–60 Hz in {a['seconds']:.2f} s by "
          f"'{frf.method}' ({a['route_reason']}); memory {a['memory_bytes'] / 2**20:.1f} MiB; "
          f"peak RSS {a['peak_rss_bytes'] / 2**20:.0f} MiB")
    # check at 5 frequencies against SuperLU solves of the n × n dynamic stiffness
    import scipy.sparse.linalg as spl

    M, C, K = eq.mass, eq.damping, eq.stiffness
    worst = 0.0
    scale = np.abs(frf.values).max(axis=(1, 2))
    scale[scale == 0] = 1.0
    for k in np.linspace(0, len(f) - 1, 5).astype(int):
        s = 2j * np.pi * f[k]
        X = spl.splu((s * s * M + s * C + K).tocsc()).solve(
            eq.input_matrix.astype(complex))
        H = (eq.output_q + s * eq.output_v + s * s * eq.output_a) @ X
        worst = max(worst, float(np.max(np.abs(H - frf.values[:, :, k]) / scale[:, None])))
    print(f"  FRF vs SuperLU solves at 5 frequencies: max relative difference {worst:.1e}")
    by_f = a.get("error_estimate_by_frequency")
    if by_f is not None:
        trunc = ~np.isnan(by_f)
        print(f"  per-frequency error estimate: {int(trunc.sum())} frequencies by truncation "
              f"(largest estimate {np.nanmax(by_f) if trunc.any() else float('nan'):.1e}), "
              f"{int((~trunc).sum())} solved directly")
    time_response(eq, modes, args.steps)


def time_response(eq, modes, steps: int) -> None:
    """The train's response to a smooth force pulse (sin² over 10 s, content below 0.2 Hz, so
    within the modes' reach) by ``largescale.simulate`` on the modes found plus the static
    residual, against an independent route: Newmark's average-acceleration rule (trapezoidal,
    β = 1/4, γ = 1/2; Newmark, J. Eng. Mech. Div. ASCE 85 (1959) 67–94) on the full sparse
    equations, one SuperLU factorisation of ``K + (2/h) C + (4/h²) M`` and one solve per
    step.  The two differ by the truncation (mode acceleration) and by the trapezoidal rule's
    O((ωh)²/12) phase error; the difference is reported, not attributed to either."""
    import scipy.sparse.linalg as spl

    h = 1e-3
    t = np.arange(steps) * h
    T = 10.0
    force = 1.0e4 * np.where(t < T, np.sin(np.pi * t / T) ** 2, 0.0)
    name = eq.inputs[0]
    t0 = time.perf_counter()
    out = ls.simulate(eq, t, {name: force}, modes=modes)
    t_rr = time.perf_counter() - t0
    y = np.column_stack([out[o] for o in eq.outputs])
    M, C, K = eq.mass, eq.damping, eq.stiffness
    P = eq.input_matrix[:, 0]
    t0 = time.perf_counter()
    lu = spl.splu((K + (2 / h) * C + (4 / h ** 2) * M).tocsc())
    lu_m = spl.splu(M.tocsc())
    n = eq.n_dofs
    q, v = np.zeros(n), np.zeros(n)
    acc = lu_m.solve(P * force[0] - C @ v - K @ q)
    Yq, Yv, Ya = eq.output_q, eq.output_v, eq.output_a
    ref = np.empty_like(y)
    ref[0] = Yq @ q + Yv @ v + Ya @ acc
    for k in range(1, steps):
        # q_{k+1} from K_eff q_{k+1} = P u_{k+1} + M (4/h² q + 4/h v + a) + C (2/h q + v)
        rhs = P * force[k] + M @ ((4 / h ** 2) * q + (4 / h) * v + acc) + C @ ((2 / h) * q + v)
        q_new = lu.solve(rhs)
        v_new = (2 / h) * (q_new - q) - v
        acc = (4 / h ** 2) * (q_new - q) - (4 / h) * v - acc
        q, v = q_new, v_new
        ref[k] = Yq @ q + Yv @ v + Ya @ acc
    t_nm = time.perf_counter() - t0
    peak = np.abs(ref).max(axis=0)
    live = peak > 1e-12 * peak.max()
    diff = np.abs(y - ref).max(axis=0)[live] / peak[live]
    overall = float(np.abs(y - ref).max() / peak.max())
    print(f"  time response, {steps} steps of {h:g} s, force pulse on '{name}': "
          f"largescale.simulate ({out.data.attrs['n_modes']} modes + static residual) "
          f"{t_rr:.2f} s, memory {out.data.attrs['memory_bytes'] / 2**20:.1f} MiB; Newmark "
          f"(trapezoidal, sparse LU) {t_nm:.2f} s; largest difference per output relative "
          f"to its peak {diff.max():.1e} (median {np.median(diff):.1e}), relative to the "
          f"largest output peak {overall:.1e}; output peaks "
          + ", ".join(f"{v:.1e}" for v in peak[live]))
    est = np.array([out.data[o].attrs["truncation_error_estimate"] for o in eq.outputs])
    print(f"  railrig's truncation error estimate ({out.data.attrs['error_check_frequencies']} "
          f"check frequencies): relative to the largest output peak "
          f"{out.data.attrs['truncation_error_estimate_relative']:.1e}; Newmark difference / "
          f"estimate per output " + ", ".join(f"{v:.2f}" for v in np.abs(y - ref).max(axis=0)
                                              / np.maximum(est, 1e-300)))


def check_estimate() -> None:
    """The time-response truncation error estimate against the true error: a 10-coach train
    with 3 carbody segments (540 DOF, small enough for a dense reference), a sin² pulse of 3 s
    on the first input, 6 000 steps of 1 ms, with 50, 150 and 400 modes; the reference is
    ``scipy.signal.lsim`` (exact discretisation for piecewise-linear inputs) on the full state
    space."""
    import scipy.signal as sps

    import railrig

    model = train_model(10, 3)
    eq = ls.second_order(model)
    sys_ = railrig.state_space(model)
    h, steps, T = 1e-3, 6000, 3.0
    t = np.arange(steps) * h
    force = 1.0e4 * np.where(t < T, np.sin(np.pi * t / T) ** 2, 0.0)
    name = eq.inputs[0]
    j = sys_.inputs.index(name)
    _, ref, _ = sps.lsim((sys_.A, sys_.B[:, [j]], sys_.C, sys_.D[:, [j]]), force, t,
                         interp=True)
    peak = np.abs(ref).max()
    print(f"train of 10 coaches x 3 segments: {eq.n_dofs} DOF; sin² pulse of {T:g} s on "
          f"'{name}', {steps} steps of {h:g} s; reference scipy.signal.lsim")
    print("  modes  reach Hz  true error / peak  estimate / peak  true / estimate per output "
          "(<= 1: bounded)  s")
    for n_modes in (50, 150, 400):
        modes = ls.lowest_modes(eq, n_modes)
        t0 = time.perf_counter()
        out = ls.simulate(eq, t, {name: force}, modes=modes)
        sec = time.perf_counter() - t0
        y = np.column_stack([out[o] for o in eq.outputs])
        err = np.abs(y - ref).max(axis=0)
        est = np.array([out.data[o].attrs["truncation_error_estimate"] for o in eq.outputs])
        print(f"  {n_modes:5d}  {modes.radius / (2 * np.pi):8.2f}  {err.max() / peak:17.1e}  "
              f"{est.max() / peak:15.1e}  " + " ".join(f"{v:.2f}" for v in err / est)
              + f"  {sec:.2f}")


if __name__ == "__main__":
    main()
