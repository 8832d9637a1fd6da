"""Time responses to deterministic inputs: exact discretisation and fast recursion.

Discretisation (Van Loan 1978; docs/theory/discretisation.md) over a step ``h`` (s)::

    ZOH  expm([[A, B], [0, 0]] h) = [[Φ, Γ0], [0, I]]          u constant on [t_k, t_k+1)
    FOH  expm([[A h, B h, 0], [0, 0, I], [0, 0, 0]]) = [[Φ, Γ0, Γ1], …]   u linear on it

so that ``x_{k+1} = Φ x_k + Γ0 u_k + Γ1 (u_{k+1} − u_k)`` (Γ1 = 0 for ZOH), exactly for inputs
of that shape.

:func:`simulate` runs this recursion in the eigenvector basis of A (``A = V Λ V⁻¹``): every
mode is an independent scalar recursion ``z_{k+1} = e^{λh} z_k + r_k`` evaluated by a
vectorised two-level scan, one conjugate of each complex pair only (the other is its conjugate
for real inputs), in chunks of time so that a 10⁶-step run holds only the outputs.  Eigenvalues
with ill-conditioned eigenvectors (a rigid-body Jordan pair, nearly defective pairs) are split
off into a small block, the same split as the frequency response's modal route, and run as a
lifted block recursion; when that split fails the dense recursion with Φ, Γ0, Γ1 is used.

Outputs ``y = C x + D u + D1 u'``.  The rate ``u'`` at the sample instants is the signal's
analytic derivative when the :class:`~railrig.analysis.signals.Signal` provides one (step, ramp,
sine,
chirp, their sums, scalings and delays) and has no content above the Nyquist frequency
``1/(2h)`` (above it :func:`simulate` warns, and the rate follows the aliased samples as the
value does, :func:`above_nyquist_as_sampled`); otherwise (sampled signals, plain arrays) it is the
central difference of the samples, ``(u_{k+1} − u_{k−1}) / 2h``, one-sided second-order at the
ends (:func:`numpy.gradient`).  For a piecewise-linear input that is the mean of the slopes of
the two adjacent intervals.

Impulses (:class:`~railrig.analysis.signals.Impulse`, area ``a`` at ``t0``, which must be a sample
instant) jump the state by ``B a`` at ``t0``; the value reported at ``t0`` is the one just after
the jump; Dirac terms of the outputs themselves (``D a δ(t)``) are not representable and are left
out.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import xarray as xr

from ..equations.decoupling import independent_parts, part_system
from ..equations.statespace import StateSpace, as_system
from ..errors import AnalysisError, InputError, RailrigWarning, check_labels
from ..io import atomic_path, atomic_write_text
from ..model import Model
from .basis_refinement import refine_block_diagonal
from .frequency import ModalForm
from .numerics import balanced, balancing_scale, one_thread
from .signals import Sampled, Signal

__all__ = [
    "DiscreteStateSpace", "TimeResponse", "discretize", "simulate", "simulate_stream",
    "initial_condition", "mode_initial_condition", "discrete_frequency_response", "modal_gains",
    "GrowthWarning", "GROWTH_WARNING",
]

#: Whether the output stage of :func:`simulate` runs in a second thread (default: on machines
#: with two cores or more, unless the environment variable ``RAILRIG_SIMULATE_THREADS`` is
#: ``1``); the results are the same either way, operation for operation
OUTPUT_THREAD = (os.cpu_count() or 1) > 1 and os.environ.get("RAILRIG_SIMULATE_THREADS",
                                                              "") != "1"
MODAL_COND_LIMIT = 1.0e6  # cond(V) above which the dense recursion is used (see frequency.py)
# samples per chunk: the scan arrays (chunk × modes, complex) stay near the 2 MB L2 cache;
# CPU time of 3·10⁵ steps, median of 5: 2^12 0.77 s against 2^14 0.98 s on the hydraulic
# stand (65 modes), 0.26 against 0.34 s on the coach, 0.22 against 0.31 s on a 100-state
# chain; 2^10–2^11 no better (per-chunk overhead); 2^14 was 1.6x faster than 2^16
_CHUNK = 1 << 12


@dataclass(frozen=True, eq=False)
class DiscreteStateSpace:
    """``x_{k+1} = Φ x_k + Γ0 u_k + Γ1 (u_{k+1} − u_k)``, ``y_k = C x_k + D u_k + D1 u'_k``.

    ``dt`` in s; ``method`` is ``"zoh"`` (Γ1 = 0) or ``"foh"``.
    """

    Phi: np.ndarray
    Gamma0: np.ndarray
    Gamma1: np.ndarray
    C: np.ndarray
    D: np.ndarray
    D1: np.ndarray
    dt: float
    method: str
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def standard_form(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(Ad, Bd, Cd, Dd)`` of the equivalent standard discrete system (no D1 term).

        For FOH the state is ``ξ_k = x_k − Γ1 u_k`` so ``ξ_{k+1} = Φ ξ_k + (Γ0 + (Φ − I) Γ1)
        u_k``, ``y_k = C ξ_k + (D + C Γ1) u_k`` (Franklin, Powell & Workman, Digital Control,
        3rd ed., §6.3.2).
        """
        if self.method == "zoh":
            return self.Phi, self.Gamma0, self.C, self.D
        n = self.Phi.shape[0]
        Bd = self.Gamma0 + (self.Phi - np.eye(n)) @ self.Gamma1
        return self.Phi, Bd, self.C, self.D + self.C @ self.Gamma1


def discretize(system: StateSpace | Model, dt: float, method: str = "zoh") -> DiscreteStateSpace:
    """Exact discretisation for piecewise-constant (``"zoh"``) or -linear (``"foh"``) inputs.

    Parameters
    ----------
    system : StateSpace or Model
    dt : float
        Sample interval, s (> 0).
    method : {"zoh", "foh"}

    Returns
    -------
    DiscreteStateSpace
    """
    sys_ = as_system(system)
    if not dt > 0:
        raise InputError(f"time step must be > 0 s (got {dt})")
    if method not in ("zoh", "foh"):
        raise InputError(f"discretisation method must be 'zoh' or 'foh' (got '{method}')")
    n, m = sys_.B.shape
    if method == "zoh":
        blk = np.zeros((n + m, n + m))
        blk[:n, :n] = sys_.A * dt
        blk[:n, n:] = sys_.B * dt
        E = sla.expm(blk)
        Phi, G0, G1 = E[:n, :n], E[:n, n:], np.zeros((n, m))
    else:
        blk = np.zeros((n + 2 * m, n + 2 * m))
        blk[:n, :n] = sys_.A * dt
        blk[:n, n:n + m] = sys_.B * dt
        blk[n:n + m, n + m:] = np.eye(m)
        E = sla.expm(blk)
        Phi, G0, G1 = E[:n, :n], E[:n, n:n + m], E[:n, n + m:]
    return DiscreteStateSpace(Phi, G0, G1, sys_.C, sys_.D, sys_.D1, float(dt), method,
                              sys_.states, sys_.inputs, sys_.outputs)


@dataclass(frozen=True, eq=False)
class TimeResponse:
    """A labelled time response.

    Attributes
    ----------
    data : xarray.Dataset
        Coord ``time`` (s); one variable per output (``attrs["units"]``); with states, the
        variable ``states`` with dims (time, state).
    """

    data: xr.Dataset

    @property
    def time(self) -> np.ndarray:
        return self.data.coords["time"].values

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(str(v) for v in self.data.attrs.get("outputs", ()))

    def __getitem__(self, name: str) -> np.ndarray:
        check_labels("output", [name], list(self.data.data_vars))
        return self.data[name].values

    @property
    def states(self) -> xr.DataArray | None:
        return self.data["states"] if "states" in self.data else None

    def to_csv(self) -> str:
        """CSV text: ``time`` then one column per output."""
        cols = [self.time] + [self.data[o].values for o in self.outputs]
        arr = np.column_stack(cols)
        lines = [",".join(["time"] + list(self.outputs))]
        lines += [",".join(repr(float(v)) for v in row) for row in arr]
        return "\n".join(lines) + "\n"

    def write_csv(self, path: str | os.PathLike) -> None:
        atomic_write_text(path, self.to_csv())

    def to_netcdf(self, path: str | os.PathLike) -> None:
        """Write the dataset to netCDF (h5netcdf engine), atomically."""
        with atomic_path(path) as tmp:
            self.data.to_netcdf(tmp, engine="h5netcdf")

    def plot(self, path=None, **kw):
        """Output histories against time (see :func:`railrig.plotting.time_plot`)."""
        from ..plotting import time_plot

        return time_plot(self, path=path, **kw)


# ----------------------------------------------------------------------------- helpers
def _time_grid(time) -> tuple[np.ndarray, float]:
    t = np.asarray(time, dtype=float).ravel()
    if len(t) < 2:
        raise InputError("time needs at least 2 samples")
    d = np.diff(t)
    h = (t[-1] - t[0]) / (len(t) - 1)
    if not h > 0 or np.max(np.abs(d - h)) > 1e-9 * max(abs(h), abs(t[-1])):
        raise InputError("time must be uniformly spaced and increasing (simulate uses an "
                         "exact discretisation with one step)")
    return t, float(h)


def _input_sources(sys_: StateSpace, inputs: Mapping[str, object] | None,
                   t: np.ndarray | None) -> dict[int, object]:
    inputs = dict(inputs or {})
    pos = check_labels("input", list(inputs), sys_.inputs)
    out: dict[int, object] = {}
    for j, (name, src) in zip(pos, inputs.items(), strict=True):
        if isinstance(src, Signal):
            out[j] = src
        else:
            arr = np.asarray(src, dtype=float)
            if t is None or arr.shape != t.shape:
                raise InputError(f"input '{name}': samples must match the time grid "
                                 f"({None if t is None else t.shape}), got {arr.shape}")
            out[j] = _OnGrid(t, arr, name=name)
    return out


@dataclass(frozen=True)
class _OnGrid(Sampled):
    """Samples given on the simulation's own time grid: read by index, not interpolated
    (a binary search per sample otherwise; 0.3 s of a 10⁶-step run with 8 inputs)."""




def _eval_inputs(sources: dict[int, object], m: int, tt: np.ndarray, h: float,
                 need_rate: bool, idx: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """(L, m) values and, when needed, rates at times tt (with one sample of margin); ``idx``
    are the sample numbers of tt on the simulation grid (for inputs given on it)."""
    U = np.zeros((len(tt), m))
    dU = np.zeros((len(tt), m)) if need_rate else None
    for j, sig in sources.items():
        U[:, j] = sig.values[idx] if idx is not None and isinstance(sig, _OnGrid) else sig(tt)
        if need_rate:
            d = sig.derivative(tt) if sig.has_derivative else None
            if d is None:
                # central difference on the grid; second-order one-sided at record ends
                ext = np.concatenate(([tt[0] - h], tt, [tt[-1] + h]))
                vals = sig(ext)
                d = (vals[2:] - vals[:-2]) / (2 * h)
                if isinstance(sig, Sampled):
                    first, last = sig.time[0], sig.time[-1]
                    lo = np.isclose(tt, first)
                    hi = np.isclose(tt, last)
                    if lo.any():
                        v = sig(tt[lo] + np.array([[0.0], [h], [2 * h]]))
                        d[lo] = (-3 * v[0] + 4 * v[1] - v[2]) / (2 * h)
                    if hi.any():
                        v = sig(tt[hi] - np.array([[0.0], [h], [2 * h]]))
                        d[hi] = (3 * v[0] - 4 * v[1] + v[2]) / (2 * h)
            dU[:, j] = d
    return U, dU


def _impulse_kicks(sources: dict[int, object], t0: float, h: float, n_steps: int,
                   m: int) -> dict[int, np.ndarray]:
    """{sample index: (m,) impulse areas}."""
    kicks: dict[int, np.ndarray] = {}
    for j, sig in sources.items():
        if not isinstance(sig, Signal):
            continue
        for ti, area in sig.impulses():
            k = (ti - t0) / h
            kr = int(round(k))
            if abs(k - kr) > 1e-6 or kr < 0 or kr >= n_steps:
                raise InputError(f"impulse at t = {ti} s is not a sample instant of the time "
                                 f"grid (t0 = {t0} s, dt = {h} s, {n_steps} samples)")
            kicks.setdefault(kr, np.zeros(m))[j] += area
    return kicks


def modal_gains(lam: np.ndarray, h: float, method: str):
    """Per-eigenvalue exact gains: e^{λh}, ∫₀ʰ e^{λσ} dσ and ∫₀ʰ e^{λ(h−σ)} σ/h dσ."""
    lh = lam * h
    small = np.abs(lh) < 1e-4  # series to O((λh)³): rounding-limited, no cancellation
    with np.errstate(divide="ignore", invalid="ignore"):
        g0 = np.where(small, h * (1 + lh / 2 + lh ** 2 / 6 + lh ** 3 / 24), np.expm1(lh) / lam)
        g1 = np.where(small, h * (0.5 + lh / 6 + lh ** 2 / 24 + lh ** 3 / 120),
                      (np.expm1(lh) - lh) / (lam * lh))
    return np.exp(lh), g0, (g1 if method == "foh" else np.zeros_like(g1))


class ModalRecursion:
    """The exact recursion in a block-diagonal basis of A.

    A (balanced) is split by an ordered real Schur form and a Sylvester equation into a small
    block ``A_r`` of the eigenvalues whose eigenvectors are ill-conditioned (rigid-body Jordan
    pairs, nearly defective pairs; eigenvalue condition number > ``KAPPA_LIMIT``) and the rest,
    which is diagonalised.  Diagonal modes run through a two-level vectorised scan (one of each
    conjugate pair); the small block through a lifted block recursion (64 steps per matrix
    product).
    """

    KAPPA_LIMIT = 1.0e4
    MAX_BLOCK = 12
    LIFT = 64
    SCAN = 16  # samples per block of the two-level diagonal-mode scan

    def __init__(self, sys_: StateSpace, h: float, method: str, oo: list[int],
                 x0: np.ndarray | None = None, duration: float | None = None):
        self.ok = False
        bal = balanced(sys_)
        self.sc = balancing_scale(sys_.A)
        # the split of A into a small ill-conditioned block and a diagonalised rest is the
        # frequency response's (one real Schur form, trsen, trsyl)
        form = ModalForm(bal, self.KAPPA_LIMIT, self.MAX_BLOCK)
        if not form.ok:
            return
        q = form.q
        # one refinement step of the basis with an extended-precision residual (the
        # decomposition reproduces A only to ε‖A‖; see basis_refinement)
        basis = refine_block_diagonal(bal.A, form.lam, form.Vx, form.Wx,
                                      *((form.T11, form.Sr, form.Sinv_r) if q else ()))
        self.refinement = basis
        if q:
            # block: ξ = Sinv_r x_b ; modes: z = Wx x_b
            T11 = basis.T11
            self.T11 = T11
            self.Wr = basis.Sinv_r
            self.Cr = bal.C[oo] @ basis.Sr
            ss_r = StateSpace(T11, self.Wr @ bal.B, self.Cr, np.zeros((len(oo), bal.B.shape[1])),
                              tuple(f"r{i}" for i in range(q)), bal.inputs,
                              tuple(bal.outputs[o] for o in oo))
            d = discretize(ss_r, h, method)
            self.Phr, self.G0r, self.G1r = d.Phi, d.Gamma0, d.Gamma1
            P = np.empty((self.LIFT + 1, q, q))
            P[0] = np.eye(q)
            for i in range(1, self.LIFT + 1):
                P[i] = self.Phr @ P[i - 1]
            self.P = P
            # lower block-Toeplitz map of r_{b,0..L-1} to the forced part of ξ_{b,0..L-1}
            L = self.LIFT
            M = np.zeros((L, q, L, q))
            for i in range(1, L):
                for j in range(i):
                    M[i, :, j, :] = P[i - 1 - j]
            self.M = M.reshape(L * q, L * q)
        lamd, Wd, Vd = basis.lam, basis.W, basis.V      # Vd in balanced state coordinates
        self.q = q
        keep = lamd.imag >= 0  # LAPACK returns conjugate pairs with conjugate vectors
        # modes that the inputs cannot excite or the outputs cannot see (symmetry: vertical
        # actuators and lateral modes) contribute at most |w_i B| |C v_i| / |Re λ_i| to the
        # output; drop those below 1e-13 of the largest such bound (rounding level) on every
        # output.  Per output: outputs of different units and scales (accelerations of
        # 1e4 m/s², currents of 1 A) share the modes, and a mode negligible next to the
        # largest output can carry all of a small one
        wb = np.abs(Wd @ bal.B).max(axis=1) if bal.B.size else np.zeros(len(lamd))
        cv = np.abs(bal.C[oo] @ Vd) if len(oo) else np.zeros((0, len(lamd)))
        # what a unit input makes of mode i at most: ∫₀^∞ |e^{λτ}| dτ = 1/|Re λ| for a decaying
        # mode; a growing one (Re λ > 0, an unstable system) reaches ∫₀^T e^{Re λ τ} dτ =
        # expm1(Re λ T)/Re λ over a record of length T, and e^{Re λ T} from x0 — with the
        # decay bound alone a weakly excited unstable mode was pruned and the growth it
        # dominates the record with lost (exponent capped at 200: a mode growing by e²⁰⁰ is
        # kept, and others below 1e-13 of it are rounding beside it)
        growth = np.ones(len(lamd))
        with np.errstate(divide="ignore"):
            gain = 1.0 / np.maximum(np.abs(lamd.real), 1e-300 + 1e-12 * np.abs(lamd))
            if duration is not None:
                up = lamd.real > 0
                st = np.minimum(lamd.real[up] * duration, 200.0)
                growth[up] = np.exp(st)
                gain[up] = np.maximum(gain[up], np.expm1(st) / lamd.real[up])
            bound = (wb * gain)[None, :] * cv                               # (p, modes)
        top = bound.max(axis=1, initial=0.0)[:, None]
        seen = np.any((bound >= 1e-13 * top) & (top > 0), axis=0)
        if x0 is not None and np.any(x0):
            # the free response from x0: mode i contributes |w_i x0| |C v_i| at most, which
            # the input bound does not see (a mode no input reaches, started by x0 — its
            # output would be lost); pruned on the same rounding level of its own kind
            free = (np.abs(Wd @ (np.asarray(x0, dtype=float) / self.sc)) * growth)[None, :] * cv
            top_x = free.max(axis=1, initial=0.0)[:, None]
            seen |= np.any((free >= 1e-13 * top_x) & (top_x > 0), axis=0)
        keep &= seen
        self.n_pruned = int(np.sum(lamd.imag >= 0) - np.sum(keep))
        weight = np.where(lamd[keep].imag > 0, 2.0, 1.0)
        self.lam = lamd[keep]
        self.W = Wd[keep]
        self.WB = self.W @ bal.B
        self.CV = (bal.C[oo] @ Vd[:, keep]) * weight[None, :]
        self.a, self.g0, self.g1 = modal_gains(self.lam, h, method)
        # r_k = [u_k, u_{k+1} − u_k] @ P, with P (2m, r) complex, evaluated as ONE real GEMM
        # whose interleaved (re, im) result is viewed as complex
        P = np.vstack([(self.WB * self.g0[:, None]).T, (self.WB * self.g1[:, None]).T])
        self.Pri = np.empty((P.shape[0], 2 * P.shape[1]))
        self.Pri[:, 0::2], self.Pri[:, 1::2] = P.real, P.imag
        # y = Re(CV z) = [Re z, Im z] interleaved @ [Re CV; −Im CV] interleaved
        self.CVri = np.empty((2 * self.CV.shape[1], self.CV.shape[0]))
        self.CVri[0::2], self.CVri[1::2] = self.CV.real.T, -self.CV.imag.T
        Lb = self.SCAN
        k = np.arange(Lb)
        with np.errstate(under="ignore"):
            self.powers = self.a[:, None] ** (k + 1)[None, :]              # (r, Lb)
            self.aL = self.a ** Lb
        self.ok = True

    def initial(self, x0: np.ndarray):
        xb = x0 / self.sc
        z = (self.W @ xb).astype(complex)
        xi = self.Wr @ xb if self.q else None
        return z, xi

    def kick(self, dx: np.ndarray):
        """The jump of (z, ξ) for a jump dx of the physical state."""
        xb = dx / self.sc
        return self.W @ xb, (self.Wr @ xb if self.q else None)

    def scan(self, z0: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Y (L, r) with Y_k = Z_{k+1}, where Z_0 = z0, Z_{k+1} = a ⊙ Z_k + R_k; and Z_L.

        Two-level scan: the samples are cut into blocks of SCAN; the zero-start solution
        inside every block is SCAN vectorised steps over all blocks and modes at once; the
        block carries ``c_{b+1} = a^SCAN c_b + (block end)`` are an inclusive scan over the
        L/SCAN blocks by recursive doubling.  All powers of ``a`` have modulus ≤ 1 for stable
        modes, so nothing grows."""
        L, r = R.shape
        Lb = self.SCAN
        nb = -(-L // Lb)
        if nb * Lb == L and R.flags["C_CONTIGUOUS"]:
            local = R.reshape(nb, Lb, r)          # in place: R is not used afterwards
        else:
            local = np.zeros((nb, Lb, r), dtype=complex)
            local.reshape(nb * Lb, r)[:L] = R
        a = self.a
        tmp = np.empty((nb, r), dtype=complex)
        for u in range(1, Lb):
            np.multiply(local[:, u - 1, :], a, out=tmp)
            local[:, u, :] += tmp
        # carries c_b = Σ_{j≤b} (a^SCAN)^(b−j) v_j with v = [z0, block ends]: an inclusive
        # scan by recursive doubling (log₂ nb vectorised steps over all blocks and modes; 41
        # per-mode lfilter calls measured 2.6 ms a chunk)
        c = np.empty((nb, r), dtype=complex)
        c[0] = z0
        c[1:] = local[:nb - 1, -1, :]
        mult = self.aL.copy()
        shift = 1
        while shift < nb:
            c[shift:] += mult * c[:-shift]     # the right side is evaluated first: old values
            mult *= mult
            shift *= 2
        for u in range(Lb):  # Y_k = Z_{k+1}; per offset, so the temporary stays in cache
            np.multiply(c, self.powers[:, u], out=tmp)
            local[:, u, :] += tmp
        Y = local.reshape(nb * Lb, r)[:L]
        return Y, Y[L - 1].copy()

    def _carry_maps(self, nb: int) -> tuple[np.ndarray, np.ndarray]:
        """``P_L^k`` for k = 0..nb (nb + 1, q, q) and the (nb q, nb q) lower block-Toeplitz
        matrix with blocks ``P_L^(b−j)`` (j ≤ b), cached per nb (a run has one or two)."""
        cache = self.__dict__.setdefault("_carry_cache", {})
        if nb not in cache:
            q = self.q
            pw = np.empty((nb + 1, q, q))
            pw[0] = np.eye(q)
            for k in range(1, nb + 1):
                pw[k] = self.P[self.LIFT] @ pw[k - 1]
            G = np.zeros((nb, q, nb, q))
            for b in range(nb):
                G[b, :, :b + 1, :] = pw[b::-1].transpose(1, 0, 2)
            cache[nb] = (pw, G.reshape(nb * q, nb * q))
        return cache[nb]

    def run_block(self, xi: np.ndarray, Rr: np.ndarray, L: int) -> tuple[np.ndarray, np.ndarray]:
        """ξ at L samples from ξ_0 = xi and the forcing Rr (L, q) (ξ_{k+1} = Φ ξ_k + r_k);
        returns (Ξ (L, q), ξ_L)."""
        q, Lf = self.q, self.LIFT
        nb = -(-L // Lf)
        R = np.zeros((nb * Lf, q))
        R[:L] = Rr
        Rb = R.reshape(nb, Lf * q)
        forced = (Rb @ self.M.T).reshape(nb, Lf, q)
        # ξ at the start of each lifted block: s_{b+1} = P_L s_b + e_b with
        # e_b = Φ (forced end of block b) + r_(last of block b), i.e.
        # s_b = P_L^b ξ₀ + Σ_{j<b} P_L^(b−1−j) e_j — one lower block-Toeplitz product (a
        # Python loop over the blocks measured 9 µs per block)
        e = forced[:, -1, :] @ self.Phr.T + R[Lf - 1::Lf]                  # (nb, q)
        powers, toeplitz = self._carry_maps(nb)
        starts = np.empty((nb + 1, q))
        starts[0] = xi
        starts[1:] = powers[1:] @ xi + (toeplitz @ e.ravel()).reshape(nb, q)
        Xi = np.einsum("iqr,br->biq", self.P[:Lf], starts[:nb]) + forced
        Xi = Xi.reshape(nb * Lf, q)
        # ξ_L: the start of the next lifted block when L fills the blocks, else one more step
        last = starts[nb] if nb * Lf == L else self.Phr @ Xi[L - 1] + R[L - 1]
        return Xi[:L], last


def _dense_step(Phi, G0, G1, x, U, L, kicks_local, start_index):
    """Dense recursion over one chunk of L samples (U has L or L + 1 rows); returns the states
    (L, n) and the state at the first sample after the chunk (``None`` without look-ahead)."""
    X = np.empty((L, x.shape[0]))
    for k in range(L):
        if start_index + k in kicks_local:
            x = x + kicks_local[start_index + k]
        X[k] = x
        if k + 1 < U.shape[0]:
            x = Phi @ x + G0 @ U[k] + G1 @ (U[k + 1] - U[k])
    return X, (x if U.shape[0] > L else None)


# ----------------------------------------------------------------------------- simulate
def simulate_stream(system: StateSpace | Model, dt: float, n_steps: int,
                    inputs: Mapping[str, Signal | np.ndarray] | None = None, *,
                    x0=None, t0: float = 0.0, method: str = "foh",
                    outputs: Sequence[str] | None = None,
                    chunk: int = _CHUNK) -> Iterator[xr.Dataset]:
    """The response in consecutive chunks of time, holding neither states nor the whole record.

    Yields ``xarray.Dataset`` pieces (coord ``time``, one variable per output) covering
    ``t0 + dt · k`` for ``k = 0 … n_steps − 1``.  Inputs are :class:`Signal` objects
    (evaluated per chunk) or arrays of length ``n_steps``.  See :func:`simulate`.
    """
    sys_ = as_system(system)
    if method not in ("zoh", "foh"):
        raise InputError(f"simulation method must be 'zoh' or 'foh' (got '{method}')")
    if not dt > 0:
        raise InputError(f"time step must be > 0 s (got {dt})")
    n_steps = int(n_steps)
    if n_steps < 2:
        raise InputError(f"need at least 2 time steps (got {n_steps})")
    oo = (check_labels("output", list(outputs), sys_.outputs) if outputs is not None
          else list(range(len(sys_.outputs))))
    full_t = None
    if inputs and any(not isinstance(v, Signal) for v in inputs.values()):
        full_t = t0 + dt * np.arange(n_steps)
    sources = _input_sources(sys_, inputs, full_t)
    names = [sys_.outputs[o] for o in oo]
    for tt, Y, _ in _run(sys_, float(dt), n_steps, sources, x0, float(t0), method, oo,
                         int(chunk), want_states=False):
        yield _dataset(sys_, oo, names, tt, Y, None, method, float(dt), transposed=True)


def _dataset(sys_, oo, names, tt, Y, X, method, h, transposed=False) -> xr.Dataset:
    units = [sys_.output_units[o] for o in oo]
    # one contiguous row per output variable
    Yt = Y if transposed else np.ascontiguousarray(Y.T)
    ds = xr.Dataset(
        {nm: ("time", Yt[k], {"units": u}) for k, (nm, u) in enumerate(zip(names, units,
                                                                            strict=True))},
        coords={"time": ("time", tt, {"units": "s"})},
        attrs={"outputs": names, "method": method, "dt": h, "system": sys_.name})
    if X is not None:
        ds["states"] = (("time", "state"), X)
        ds.coords["state"] = list(sys_.states)
    return ds


def _run(sys_, h, n_steps, sources, x0, t0, method, oo, chunk, want_states, out=None):
    """Yield (time (L,), outputs (L, p), states (L, n) or None) chunk by chunk.

    The products here are skinny (chunk × tens); BLAS threads only contend for them, so each
    chunk is computed with one BLAS thread (measured 1.5–2× faster on 2 busy cores); the limit
    is lifted again before every ``yield``, so the caller's code is not affected."""
    gen = _run_chunks(sys_, h, n_steps, sources, x0, t0, method, oo, chunk, want_states, out)
    while True:
        with one_thread():
            try:
                item = next(gen)
            except StopIteration:
                return
        yield item


class GrowthWarning(RailrigWarning):
    """The system is unstable and the response grows over the record (see
    :func:`simulate`)."""


#: Growth over the record, ``e^{Re λ T}``, above which :func:`simulate` warns (e: an unstable
#: mode that grows by less shows as little more than a slow drift over the record)
GROWTH_WARNING = float(np.e)


def _warn_growth(sys_: StateSpace, rates: np.ndarray, duration: float) -> None:
    """A :class:`GrowthWarning` when one of ``rates`` (the real parts of the eigenvalues
    that can show, 1/s) makes the response grow by more than ``GROWTH_WARNING`` over the
    record of length ``duration``."""
    worst = float(np.max(rates, initial=-np.inf))
    if worst * duration > np.log(GROWTH_WARNING):
        warnings.warn(
            f"system '{sys_.name}' is unstable: a mode with Re λ = {worst:.4g} 1/s, so the "
            f"response grows by up to e^{worst * duration:.3g} over the {duration:.4g} s "
            "record (and so do the rounding errors relative to where it started); see "
            "railrig.equations.spectrum for the eigenvalues", GrowthWarning, stacklevel=4)


def _run_chunks(sys_, h, n_steps, sources, x0, t0, method, oo, chunk, want_states, out=None,
                submit=None):
    """See :func:`_run`; with ``out`` (p, n_steps) the outputs of every chunk are written into
    its columns directly (the yielded array is that view), so the whole record is not copied
    once more afterwards.  With ``submit`` (a callable taking a function of no arguments that
    returns whether the chunk's outputs are finite) the output stage of the modal route — the
    GEMM of the modal coordinates, the split-off block's and the feed-through terms — is
    handed to it (another thread) while the scan of the next chunk runs; the yielded array
    is then complete only once that function has run."""
    n, m = sys_.B.shape
    x = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x.shape != (n,):
        raise InputError(f"x0 must have {n} entries (the states), got {x.shape}")
    kicks = _impulse_kicks(sources, t0, h, n_steps, m)
    C, D, D1 = sys_.C[oo], sys_.D[oo], sys_.D1[oo]
    need_rate = bool(np.any(D1))
    has_d = bool(np.any(D))
    duration = h * (n_steps - 1)
    rec = None if want_states or n == 0 else ModalRecursion(sys_, h, method, oo, x, duration)
    use_modal = rec is not None and rec.ok
    if use_modal:
        driven = sorted(sources)
        rows = driven + [m + j for j in driven]
        Pri_driven = np.ascontiguousarray(rec.Pri[rows]) if driven else np.zeros((0,
                                                                                 rec.Pri.shape[1]))
        # the split-off block's forcing from the same [u_k, u_{k+1} − u_k] rows
        Gr_driven = (np.vstack([rec.G0r[:, driven].T, rec.G1r[:, driven].T]) if rec.q
                     else None)
        CVri_T = np.ascontiguousarray(rec.CVri.T)                       # (p, 2r)
        z, xi = rec.initial(x)
        kz = {k: rec.kick(sys_.B @ v) for k, v in kicks.items()}
    else:
        dense = discretize(sys_, h, method)
        kick_x = {k: sys_.B @ v for k, v in kicks.items()}
    if n and use_modal:
        # the modes the recursion keeps (those that can show in the outputs) and its block
        _warn_growth(sys_, np.concatenate([rec.lam.real, np.linalg.eigvals(rec.T11).real
                                           if rec.q else np.zeros(0)]), duration)
    elif n:
        # every mode, from the eigenvalues μ of the transition matrix: Re λ = ln|μ| / h
        _warn_growth(sys_, np.log(np.abs(np.linalg.eigvals(dense.Phi)) + 1e-300) / h, duration)
    for a in range(0, n_steps, chunk):
        b = min(n_steps, a + chunk)
        look = b < n_steps
        idx = np.arange(a, b + 1 if look else b)  # one look-ahead sample for FOH
        tt = t0 + h * idx
        U, dU = _eval_inputs(sources, m, tt, h, need_rate, idx)
        L = b - a
        X = None
        # outputs are formed as (output, time) rows, the layout of the result: no transposed
        # copies of the chunk afterwards
        if not use_modal:
            X, x_next = _dense_step(dense.Phi, dense.Gamma0, dense.Gamma1, x, U, L, kick_x, a)
            if x_next is not None:
                x = x_next
            Yt = C @ X.T
            if out is not None:
                out[:, a:b] = Yt
                Yt = out[:, a:b]
        else:
            # [u_k, u_{k+1} − u_k] of the driven inputs only (the others are zero); the
            # difference is unused at the very last sample of the record
            d = len(driven)
            Ud = U[:, driven]
            Ucat = np.empty((L, 2 * d))
            Ucat[:, :d] = Ud[:L]
            nd = len(Ud) - 1
            Ucat[:nd, d:] = Ud[1:] - Ud[:-1]
            Ucat[nd:, d:] = 0.0
            R = (Ucat @ Pri_driven).view(complex)                           # (L, r)
            Rr = Ucat @ Gr_driven if rec.q else None
            # an impulse at sample k jumps the state there: add it to r_{k−1} (the previous
            # chunk's last r when k starts a chunk), or to z itself at k = 0
            for k, (dz, dxi) in kz.items():
                if k == a == 0:
                    z = z + dz
                    if rec.q:
                        xi = xi + dxi
                elif a < k <= b and (k < b or look):
                    R[k - a - 1] += dz
                    if rec.q:
                        Rr[k - a - 1] += dxi
            z0 = z
            Ynext, z = rec.scan(z, R)                  # Ynext_k = z_{k+1}
            Xi = None
            if rec.q:
                Xi, xi = rec.run_block(xi, Rr, L)       # ξ_0 … ξ_{L−1} of the chunk, ξ_L
            Yt = np.empty((len(oo), L)) if out is None else out[:, a:b]
            stage = _OutputStage(Yt, CVri_T, z0, Ynext, L, rec.Cr if rec.q else None, Xi,
                                 D if has_d else None, D1 if need_rate else None, U, dU)
            if submit is not None:
                submit(stage)
            else:
                stage()
            yield tt[:L], Yt, X
            continue
        if has_d:
            Yt += D @ U[:L].T
        if need_rate:
            Yt += D1 @ dU[:L].T
        yield tt[:L], Yt, X


@dataclass(frozen=True, eq=False)
class _OutputStage:
    """The outputs of one chunk of the modal route from its modal coordinates, written into
    ``Yt``; calling it returns whether they are all finite."""

    Yt: np.ndarray
    CVri_T: np.ndarray
    z0: np.ndarray
    Ynext: np.ndarray
    L: int
    Cr: np.ndarray | None
    Xi: np.ndarray | None
    D: np.ndarray | None
    D1: np.ndarray | None
    U: np.ndarray
    dU: np.ndarray | None

    def __call__(self) -> bool:
        Yt, L = self.Yt, self.L
        Yt[:, 0] = self.CVri_T @ np.column_stack([self.z0.real, self.z0.imag]).ravel()
        if L > 1:
            # the GEMM writes into the result's columns (a strided view BLAS takes as is)
            np.matmul(self.CVri_T, self.Ynext[:L - 1].view(float).T, out=Yt[:, 1:])
        if self.Cr is not None:
            Yt += self.Cr @ self.Xi.T
        if self.D is not None:
            Yt += self.D @ self.U[:L].T
        if self.D1 is not None:
            Yt += self.D1 @ self.dU[:L].T
        return bool(np.isfinite(Yt).all())


def simulate(system: StateSpace | Model, time,
             inputs: Mapping[str, Signal | np.ndarray] | None = None, *, x0=None,
             method: str = "foh", outputs: Sequence[str] | None = None,
             states: bool = False) -> TimeResponse:
    """The response ``y(t)`` to input signals, exact for piecewise-linear (FOH) or piecewise-
    constant (ZOH) inputs between the samples.

    Parameters
    ----------
    system : StateSpace or Model
    time : array_like
        Uniformly spaced sample instants, s.
    inputs : mapping
        ``{input label: Signal or array over time}``; inputs not named are zero.  Units are the
        inputs' (N, N m, m).
    x0 : array_like, optional
        Initial state at ``time[0]`` (see :func:`initial_condition`,
        :func:`mode_initial_condition`); zero by default.
    method : {"foh", "zoh"}
        Interpolation of the inputs between samples.
    outputs : sequence of str, optional
        Outputs to compute (all by default).
    states : bool
        Also return the state history (dense recursion; slower for long records).

    Returns
    -------
    TimeResponse
        Dataset with coord ``time`` (s), one variable per output.

    Notes
    -----
    Rate feed-through ``D1 u'`` uses the analytic derivative of the signal where available,
    else the central difference (see the module docstring).  On two cores or more the output
    products of one chunk of samples run in a second thread while the next chunk is scanned
    (:data:`OUTPUT_THREAD`); the record is the same either way.
    """
    sys_ = as_system(system)
    t, h = _time_grid(time)
    if method not in ("zoh", "foh"):
        raise InputError(f"simulation method must be 'zoh' or 'foh' (got '{method}')")
    oo = (check_labels("output", list(outputs), sys_.outputs) if outputs is not None
          else list(range(len(sys_.outputs))))
    inputs = above_nyquist_as_sampled(inputs, h)
    sources = _input_sources(sys_, inputs, t)
    run_sys, run_x0 = (sys_, x0) if states else _responding_part(sys_, sources, x0, oo)
    # outputs are written chunk by chunk into one (output, time) array: no concatenation and
    # no transposed copy of the whole record afterwards
    Yt = np.empty((len(oo), len(t)))
    X = None
    finite = True
    pending: list = []
    # two threads when there are two cores: the output GEMM of a chunk runs while the scan
    # of the next one does (both release the GIL inside numpy and BLAS); one BLAS thread
    # each for the whole run (see _run), and at most two chunks in flight
    with one_thread(), ThreadPoolExecutor(1) as pool:
        def submit(stage):
            if len(pending) >= 2:
                pending[-2].result()
            pending.append(pool.submit(stage))

        for _, Y, Xc in _run_chunks(run_sys, h, len(t), sources, run_x0, float(t[0]), method,
                                    oo, _CHUNK if not states else max(_CHUNK, len(t)),
                                    want_states=states, out=Yt,
                                    submit=submit if OUTPUT_THREAD else None):
            if states:
                X = Xc
                finite = finite and bool(np.isfinite(Y).all())
            elif not OUTPUT_THREAD:
                finite = finite and bool(np.isfinite(Y).all())  # per chunk, while in cache
        finite = all([f.result() for f in pending]) and finite
    if not finite:
        raise AnalysisError(f"system '{sys_.name}': the response overflowed (unstable system "
                            "over this duration)")
    names = [sys_.outputs[o] for o in oo]
    return TimeResponse(_dataset(sys_, oo, names, t, Yt, X, method, h, transposed=True))


def _responding_part(sys_: StateSpace, sources: dict[int, object], x0, oo: list[int]):
    """The system reduced to the independent parts of its states
    (:mod:`railrig.equations.decoupling`) that can show in the outputs ``oo``: those reached
    by a driven input or started from a non-zero initial state, and seen by one of the
    outputs; and the initial state on them.  The others stay at zero or are not seen, so the
    outputs are exactly those of the whole system.  The system itself when nothing can be
    left out (or nothing would be left, or ``x0`` is not a state vector: the whole system then
    says what is wrong)."""
    n = sys_.n_states
    x = None if x0 is None else np.asarray(x0, dtype=float).ravel()
    if n == 0 or (x is not None and x.shape != (n,)):
        return sys_, x0
    driven = np.zeros(n, dtype=bool)
    if sources:
        driven |= np.any(sys_.B[:, sorted(sources)] != 0, axis=1)
    if x is not None:
        driven |= x != 0
    parts = independent_parts(sys_.A, driven[:, None], sys_.C[oo])
    if not parts.idle_states or not parts.active:
        return sys_, x0
    keep = np.sort(np.concatenate(parts.active))
    return part_system(sys_, keep, feedthrough=True), None if x is None else x[keep]


@dataclass(frozen=True)
class _SamplesOnly(Signal):
    """A signal whose rate ``u'`` is taken from its samples (central differences), not from
    its analytic derivative: for content above the Nyquist frequency, where the samples
    alias the signal and the analytic rate would describe another signal than the one
    simulated."""

    signal: Signal
    has_derivative = False

    def __call__(self, t):
        return self.signal(t)

    def impulses(self):
        return self.signal.impulses()


def above_nyquist_as_sampled(inputs, h: float):
    """Warn about every input with content above the Nyquist frequency ``1/(2h)`` and make
    its rate ``u'`` (the ``D1`` term) follow the samples, as its value does.

    A sine of 5 Hz sampled every 0.5 s is 0 at every sample: the simulated input is zero,
    so the rate must be zero too (its analytic derivative ±2π·5 would give accelerations of
    a motion that is not simulated).
    """
    from .signals import highest_frequency

    if not inputs:
        return inputs
    nyquist = 0.5 / h
    out = dict(inputs)
    for name, sig in inputs.items():
        f = highest_frequency(sig) if isinstance(sig, Signal) else None
        if f is not None and f > nyquist:
            warnings.warn(f"input '{name}' has content at {f:g} Hz, above the Nyquist "
                          f"frequency {nyquist:g} Hz of the time step {h:g} s: the samples "
                          "alias it; its rate u' is taken from the samples too (use a step "
                          f"below {0.5 / f:g} s)", RailrigWarning, stacklevel=3)
            out[name] = _SamplesOnly(sig)
    return out


# ----------------------------------------------------------------------------- initial states
def initial_condition(system: StateSpace | Model, values: Mapping[str, float] | None = None,
                      **kw: float) -> np.ndarray:
    """A state vector from ``{state label: value}`` (e.g. ``{"carbody.z": 0.01}``, m or rad;
    ``"carbody.z_dot"`` m/s or rad/s); other states zero."""
    sys_ = as_system(system)
    vals = dict(values or {})
    vals.update(kw)
    x = np.zeros(sys_.n_states)
    pos = check_labels("state", list(vals), sys_.states)
    for p, v in zip(pos, vals.values(), strict=True):
        x[p] = float(v)
    return x


def mode_initial_condition(modal, mode: int | str, amplitude: float = 1.0,
                           phase: float = 0.0) -> np.ndarray:
    """The real initial state that starts the free response purely in one mode.

    ``x0 = Re(c v)`` with ``v`` the right eigenvector of the mode (``Im λ > 0``) and ``c``
    chosen so that the largest displacement state is ``amplitude`` (m or rad) at ``phase``
    (rad); the free response is then ``x(t) = Re(c v e^{λt})`` exactly.

    Parameters
    ----------
    modal : ModalResult
        From :func:`railrig.modal_analysis`.
    mode : int or str
        Mode number (1-based) or label.
    """
    md = modal.mode(mode)
    A = modal.system.A
    v = modal.right[:, md.index]
    lam = md.eigenvalue
    resid = np.linalg.norm(A @ v - lam * v) / max(np.linalg.norm(A, 1) * np.linalg.norm(v),
                                                  1e-300)
    if resid > 1e-6:
        lam_all, V = np.linalg.eig(A)
        k = int(np.argmin(np.abs(lam_all - lam)))
        v = V[:, k]
    n_pos = len(modal.system.mechanics.position_states) if modal.system.mechanics else len(v) // 2
    k = int(np.argmax(np.abs(v[:n_pos])))
    c = amplitude * np.exp(1j * phase) / v[k]
    return np.real(c * v)


# ----------------------------------------------------------------------------- sampled FRF
def discrete_frequency_response(system: Model | StateSpace, dt: float, frequency,
                                *, inputs: Sequence[str] | None = None,
                                outputs: Sequence[str] | None = None) -> xr.DataArray:
    """FRF of the exact zero-order-hold discretisation of a system.

    ``H_d(f) = C (zI − Φ)⁻¹ Γ + D`` with ``z = exp(j 2π f dt)`` and ``Φ, Γ`` from
    :func:`railrig.analysis.timeresp.discretize`: what relates the sampled input and output
    sequences of a simulation with held inputs.

    Parameters
    ----------
    system : Model or StateSpace
    dt : float
        Hold step, s.
    frequency : array_like
        Frequencies, Hz (up to the Nyquist frequency ``1/(2 dt)``; the FRF is periodic).
    inputs, outputs : sequence of str, optional
        Labels to keep (default all).

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``, coords with units;
        ``attrs["units"]`` "(output unit)/(input unit)", ``attrs["dt_s"]``.  NaN at
        frequencies where ``zI − Φ`` is numerically singular (a pole on the unit circle,
        e.g. 0 Hz for a system with a rigid-body or nearly free mode).
    """
    from .frequency import transfer_function

    system = as_system(system).select(inputs, outputs)
    # balancing (an exact similarity, so the FRF is unchanged) keeps stiff, badly scaled
    # systems such as servo-hydraulic actuators (|A| ~ 1e12) well conditioned
    bal = balanced(system)
    zoh = discretize(bal, dt, "zoh")
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    n = zoh.Phi.shape[0]
    z = np.exp(2j * np.pi * f * dt)
    # frequencies on a pole of the discretisation (|z − μ| at rounding level, μ ∈ eig Φ,
    # e.g. 0 Hz with a rigid-body or nearly free mode) are NaN rather than rounding noise
    mu = np.linalg.eigvals(zoh.Phi)
    gap = np.min(np.abs(z[:, None] - mu[None, :]), axis=1) if n else np.ones(f.size)
    on_pole = gap <= 1e3 * np.finfo(float).eps * max(1.0, float(np.abs(mu).max(initial=0)))
    H = np.full((len(system.outputs), len(system.inputs), f.size), np.nan, dtype=complex)
    ok = np.flatnonzero(~on_pole)
    if ok.size:
        # H_d(z) = C (zI − Φ)⁻¹ Γ + D is the transfer function of (Φ, Γ, C, D) at s = z
        discrete = StateSpace(zoh.Phi, zoh.Gamma0, bal.C, bal.D, bal.states, bal.inputs,
                              bal.outputs, name=bal.name)
        H[:, :, ok] = transfer_function(discrete, z[ok]).values
    return xr.DataArray(
        H, dims=("output", "input", "frequency"),
        coords={"output": list(system.outputs), "input": list(system.inputs),
                "frequency": ("frequency", f, {"units": "Hz"}),
                "output_units": ("output", list(system.output_units)),
                "input_units": ("input", list(system.input_units))},
        attrs={"units": "(output unit)/(input unit)", "dt_s": float(dt),
               "long_name": "FRF of the zero-order-hold discretisation"},
        name="H_discrete",
    )
