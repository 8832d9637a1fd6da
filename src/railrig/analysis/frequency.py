"""Transfer-function matrices and frequency responses (the paper's "operator and spectral
transmittance").

For a system ``x' = A x + B u``, ``y = C x + D u + D1 u'`` (see :mod:`railrig.equations.statespace`)
the transfer-function matrix at a complex frequency ``s`` (1/s) is::

    H(s) = C (s I − A)⁻¹ B + D + s D1

and the frequency response is ``H(j 2π f)`` for frequencies ``f`` in Hz.  The rate
feed-through ``D1`` (outputs that depend on ``u'``, e.g. the force of a damper on a moving
base) is included exactly.  Phase is ``arg H`` in degrees, positive when the output leads
the input, unwrapped along frequency.

Numerical routes (every one on the balanced system, LAPACK gebal or its sweeps over the non-zeros
of a large sparse A, :mod:`railrig.analysis.numerics`, except ``"direct"``):

``"modal"``
    ``A = V Λ V⁻¹`` once (one LAPACK geev with left and right vectors, kept in LAPACK's real
    packing, see :class:`_PackedVectors`; the rows of ``V⁻¹`` from the left vectors, see
    :func:`_left_inverse`), then ``H = (C V) diag(1/(s − λ)) (V⁻¹ B)``
    — a rank-n sum per frequency, O(n p m) per frequency and fully vectorised.  Its rounding
    error grows with the condition numbers ``κ_k`` of the eigenvalues; eigenvalues with
    ``κ_k > 1e4`` (the Jordan pair of a rigid-body mode, nearly defective pairs) are first
    split off into a small real block by a reordered Schur form and a Sylvester equation, and
    that block is solved directly at every frequency.  Residual refinement at probe
    frequencies (spread over the grid and next to lightly damped poles, where an a-priori
    rounding bound says the sum may miss the tolerance) decides where the sum is refined (see
    :meth:`ModalForm.evaluate_auto`).
``"schur"``
    The complex Schur form ``A = Z T Zᴴ`` once (the robust route of A. J. Laub, Efficient
    multivariable frequency response computations, IEEE Trans. Automatic Control 26 (1981);
    docs/theory/frequency-response.md), then for every input column the Sylvester equation
    ``T X − X diag(s) = −Zᴴ b`` is solved for blocks of frequencies at once
    by LAPACK ``trsyl`` (triangular back-substitution,
    backward stable, O(n² F) per input column); the dual problem ``Hᵀ = Bᵀ (sI − Aᵀ)⁻¹ Cᵀ``
    when there are fewer outputs than inputs.
``"banded"``
    One banded LU (LAPACK gbsv, partial pivoting) of ``sI − A`` per frequency after a reverse
    Cuthill–McKee reordering, O(n b²) per frequency for half-bandwidth b ≤ ``BAND_MAX``
    (chains, stands, trains numbered along their length).
``"sparse"``
    The banded LU where it applies, else one sparse LU of ``sI − A`` per frequency (SuperLU,
    partial pivoting).
``"direct"``
    One dense LU solve of ``(sI − A) X = B`` per frequency: the slow reference.

``method="auto"`` estimates the cost of every route before committing to one
(:func:`route_costs`: n³ for the eigen and Schur decompositions, the bandwidth after reverse
Cuthill–McKee reordering for the banded LU, the envelope bound for SuperLU, the number of
frequencies and channels; the banded and SuperLU routes timed at three grid frequencies when
their estimate comes close to the dense routes) and
runs the cheapest; when the modal route's accuracy condition fails (the split leaves
``κ_k > 1e4``) the Schur route runs instead.  The result says which route ran and why:
``attrs["method"]``, ``attrs["route_reason"]``, ``attrs["route_estimates"]``.  Before the
choice, a system whose states fall into independent parts (no entry of A between them,
:mod:`railrig.equations.decoupling`) is solved part by part, ``H = Σ_i C_i (sI − A_i)⁻¹ B_i +
D + s D1``, each part by its own cheapest route, and the parts that no input reaches or no
output sees are left out (they add exactly zero); ``attrs["parts"]`` lists the parts solved.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.linalg as sla
import xarray as xr

from ..equations.companion import (
    CompanionForm,
    companion_form,
    eig_left_right,
    eig_packed,
    expand_packed,
)
from ..equations.decoupling import Parts, independent_parts, part_system
from ..equations.sparsity import sparse_copy
from ..equations.statespace import StateSpace, as_system
from ..errors import AnalysisError, InputError, check_labels
from ..model import Model
from .numerics import balanced as _balanced
from .numerics import balancing_scale as _balancing_scale
from .numerics import schur_eigenvalues as _schur_eigenvalues

__all__ = [
    "FrequencyResponse",
    "frequency_response",
    "transfer_function",
    "poles",
    "transmission_zeros",
    "static_gain",
    "as_system",
    "MODAL_COND_LIMIT",
    "ModalForm",
    "RouteChoice",
    "Structure",
    "route_costs",
    "structure",
    "pattern_bounds",
    "eig_left_right",
    "modal_form",
    "gemm_rate",
    "time_per_frequency",
    "parts_pay",
]

#: Largest eigenvalue condition number ``κ_k = ‖w_k‖ ‖v_k‖`` (unit-norm right vectors v, left
#: rows w of V⁻¹) kept in the diagonal part of the modal route; eigenvalues above it are split
#: off into a small block.  The modal rounding error grows like ``eps · κ`` (≈ 2e-12 at 1e4).
EIGEN_CONDITION_LIMIT = 1.0e4
MODAL_COND_LIMIT = EIGEN_CONDITION_LIMIT  # earlier name
#: Relative change (per output) at probe frequencies above which the modal result is refined.
REFINE_TOL = 3.0e-10  # a third of the 1e-9 accuracy target (relative to a dense solve)
#: Factor on the a-priori rounding bound of the modal sum before it is compared with
#: ``REFINE_TOL`` to decide whether a frequency is probed (see ModalForm.rounding_bound)
BOUND_SAFETY = 100.0
#: Spread probes run whatever the bound says
SAFETY_PROBES = 4
#: Largest number of refinement steps at a refined frequency (ModalForm.evaluate_refined):
#: the refined sets of benchmarks/accuracy.py's model variants took 1–3 steps, 4 once,
#: before the change fell below REFINE_TOL/10 or stopped halving
REFINE_STEPS = 4
#: Refinement steps (extended-precision residuals) of the direct-solve fallback
#: (ModalForm._direct): 0.3 mHz from the coach's 1.05 Hz mode the first took the error from
#: 3.2e-9 to 8.8e-13 of the output's largest |H| and the second changed it by less than
#: 1e-13 (measured with four BLAS kernel sets); two for matrices conditioned worse
DIRECT_STEPS = 2
_EPS = np.finfo(float).eps
#: Largest cost of the peak probes (:meth:`ModalForm.evaluate_auto`), as a share of the plain
#: modal sum's GEMM: a probe refines every input column at one frequency, ~8 n² m real
#: operations against 4 F r p m for the sum, so a small model (n = 64, 2 000 frequencies,
#: 10 outputs) affords ~40 peak probes and a model of 1 000 states one or two
PEAK_PROBE_SHARE = 0.25
#: An output whose largest |H| stays below ZERO_OUTPUT of ‖cₒ‖ max ‖x‖ (its row of C times
#: the largest state response; ~5 000 eps, where the smallest real output of the benchmark
#: families is 7e-7 and exactly-zero ones 1e-28 refined, ~eps plain) is zero to rounding and
#: judged on an absolute error of REFINE_TOL · NOISE_FLOOR = 3e-13 of ‖cₒ‖ max ‖x‖: the
#: rounding of a modal sum (or a dense solve) in such an output grows next to a lightly damped
#: pole of the other outputs (measured 5e-15 of ‖cₒ‖ max ‖x‖ at ζ = 0.01, 20 eps)
ZERO_OUTPUT = 1.0e-12
NOISE_FLOOR = 1.0e-3
METHODS = ("auto", "modal", "schur", "banded", "sparse", "direct")

_SCHUR_CHUNK = 48  # frequencies per trsyl call: its cost has an O(n F_chunk²) part
_CHUNK_ELEMENTS = 4_000_000  # complex numbers per frequency chunk in the modal route (64 MB)
_RESIDUE_ELEMENTS = 20_000_000  # n·p·m up to which the residue matrix is formed (320 MB)
_PM_CHUNK_ELEMENTS = 1 << 17  # complex coefficients per block of the modal GEMM (2 MB)


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A labelled frequency-response matrix ``H(j2πf)``.

    Attributes
    ----------
    data : xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``; coords ``output``/``input`` (labels),
        ``frequency`` (Hz), ``output_units``/``input_units``; ``attrs["units"]`` is
        ``"output unit / input unit"`` and ``attrs["method"]`` the route used.
    """

    data: xr.DataArray

    # -- labels
    @property
    def frequency(self) -> np.ndarray:
        """Frequencies, Hz."""
        return self.data.coords["frequency"].values

    @property
    def inputs(self) -> tuple[str, ...]:
        return tuple(str(v) for v in self.data.coords["input"].values)

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(str(v) for v in self.data.coords["output"].values)

    @property
    def method(self) -> str:
        """The numerical route that ran (see the module docstring)."""
        return str(self.data.attrs.get("method", ""))

    @property
    def attrs(self) -> dict[str, Any]:
        """Metadata: ``method``, ``route_reason`` (why that route), ``route_estimates`` (the
        estimated cost of every route, for ``method="auto"``), ``units``, ``system``."""
        return dict(self.data.attrs)

    @property
    def values(self) -> np.ndarray:
        """The complex array, shape (output, input, frequency)."""
        return self.data.values

    def _view(self, values: np.ndarray, units: str, what: str) -> xr.DataArray:
        out = xr.DataArray(values, dims=self.data.dims, coords=self.data.coords,
                           name=what, attrs={"units": units})
        return out

    # -- views
    @property
    def magnitude(self) -> xr.DataArray:
        """``|H|`` in the units of ``data``."""
        return self._view(np.abs(self.values), self.data.attrs.get("units", ""), "magnitude")

    @property
    def db(self) -> xr.DataArray:
        """``20 log10 |H|`` (dB re 1 output unit per input unit; −inf where H = 0)."""
        with np.errstate(divide="ignore"):
            vals = 20.0 * np.log10(np.abs(self.values))
        return self._view(vals, "dB", "magnitude_db")

    @property
    def phase_deg(self) -> xr.DataArray:
        """Phase in degrees, unwrapped along frequency (starting in (−180, 180])."""
        vals = np.degrees(np.unwrap(np.angle(self.values), axis=-1))
        return self._view(vals, "deg", "phase")

    @property
    def real(self) -> xr.DataArray:
        return self._view(self.values.real.copy(), self.data.attrs.get("units", ""), "real")

    @property
    def imag(self) -> xr.DataArray:
        return self._view(self.values.imag.copy(), self.data.attrs.get("units", ""), "imag")

    def channel(self, output: str, input: str) -> np.ndarray:
        """The complex response of one output to one input over frequency."""
        o = check_labels("output", [output], self.outputs)[0]
        i = check_labels("input", [input], self.inputs)[0]
        return self.values[o, i]

    def sel(self, inputs=None, outputs=None) -> FrequencyResponse:
        """The sub-matrix of the named inputs/outputs (all when ``None``)."""
        ii = check_labels("input", [inputs] if isinstance(inputs, str) else inputs,
                          self.inputs) if inputs is not None else slice(None)
        oo = check_labels("output", [outputs] if isinstance(outputs, str) else outputs,
                          self.outputs) if outputs is not None else slice(None)
        return FrequencyResponse(self.data.isel(output=oo, input=ii))

    @property
    def output_units(self) -> tuple[str, ...]:
        """SI unit of every output (``"1"`` for a pure number)."""
        return _coord_units(self.data, "output")

    @property
    def input_units(self) -> tuple[str, ...]:
        """SI unit of every input (``"1"`` for a pure number)."""
        return _coord_units(self.data, "input")

    def channel_units(self) -> np.ndarray:
        """Unit of ``H`` for every (output, input): ``"output unit/input unit"``, object
        array of shape (output, input)."""
        return np.array([[f"{ou}/{iu}" for iu in self.input_units] for ou in self.output_units],
                        dtype=object).reshape(len(self.outputs), len(self.inputs))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{"frequency_hz", "frequency_unit", "inputs", "input_units",
        "outputs", "output_units", "units", "real", "imag"}``; ``units`` is the unit of H per
        (output, input) and the arrays are nested lists in (output, input, frequency) order."""
        return {"frequency_hz": self.frequency.tolist(), "frequency_unit": "Hz",
                "inputs": list(self.inputs), "input_units": list(self.input_units),
                "outputs": list(self.outputs), "output_units": list(self.output_units),
                "units": self.channel_units().tolist(), "real": self.values.real.tolist(),
                "imag": self.values.imag.tolist()}

    def to_rows(self) -> list[dict[str, Any]]:
        """Flat rows (one per output, input, frequency) for CSV."""
        mag = np.abs(self.values)
        ph = self.phase_deg.values
        units = self.channel_units()
        rows = []
        for o, on in enumerate(self.outputs):
            for i, inn in enumerate(self.inputs):
                for k, f in enumerate(self.frequency):
                    h = self.values[o, i, k]
                    rows.append({"output": on, "input": inn, "frequency_hz": float(f),
                                 "real": float(h.real), "imag": float(h.imag),
                                 "magnitude": float(mag[o, i, k]),
                                 "phase_deg": float(ph[o, i, k]), "unit": units[o, i]})
        return rows

    def to_dataset(self) -> xr.Dataset:
        """Real and imaginary parts as a Dataset (netCDF cannot store complex numbers)."""
        units = self.data.attrs.get("units", "")
        ds = xr.Dataset({"real": self._view(self.values.real.copy(), units, "real"),
                         "imag": self._view(self.values.imag.copy(), units, "imag")})
        ds.coords["frequency"].attrs["units"] = "Hz"
        ds["H_units"] = (("output", "input"), self.channel_units().astype(str))
        ds["H_units"].attrs["description"] = "unit of H (real and imag) per output and input"
        ds.attrs.update({k: v for k, v in self.data.attrs.items() if k != "units"})
        return ds

    def plot(self, kind: str = "bode", path=None, **kw):
        """A Bode or Nyquist plot (see :func:`railrig.plotting.bode_plot`)."""
        from .. import plotting

        if kind == "bode":
            return plotting.bode_plot(self, path=path, **kw)
        if kind == "nyquist":
            return plotting.nyquist_plot(self, path=path, **kw)
        raise InputError(f"plot kind must be 'bode' or 'nyquist', got {kind!r}")


#: ``attrs["units"]`` of a response whose channels have different units: the unit of each
#: (output, input) is then ``output_units/input_units`` (see
#: :meth:`FrequencyResponse.channel_units`).
MIXED_UNITS = "output_units/input_units (per channel)"


def _coord_units(data: xr.DataArray, dim: str) -> tuple[str, ...]:
    name = f"{dim}_units"
    if name in data.coords:
        return tuple(str(u) or "1" for u in data.coords[name].values)
    return ("1",) * data.sizes[dim]


# ----------------------------------------------------------------------------- numerics
def _rc(R: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """``R @ Z`` for real R and complex Z as two real products (numpy would promote R to
    complex and do a complex product, 1.4× slower measured at 84 × 84)."""
    out = np.empty((R.shape[0], Z.shape[1]), dtype=complex)
    np.matmul(R, Z.real, out=out.real)
    np.matmul(R, Z.imag, out=out.imag)
    return out


def _cr(Z: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``Z @ R`` for complex Z and real R as two real products."""
    out = np.empty((Z.shape[0], R.shape[1]), dtype=complex)
    np.matmul(Z.real, R, out=out.real)
    np.matmul(Z.imag, R, out=out.imag)
    return out


#: Probe vectors of the biorthogonality check of the left and right eigenvectors
_BIORTH_PROBES = 4
#: Off-diagonal size of ``Uᴴ V`` relative to the diagonal entry of its row, above which (and
#: above the rounding of the product, see :func:`_left_inverse`) two eigenvectors are treated
#: as coupled: the rows of ``V⁻¹`` then satisfy ``W V = I`` to this size off the diagonal
_BIORTH_TOL = 1e-12
#: Largest share of the states in clusters of coupled left/right vectors handled block by
#: block; above it ``V⁻¹`` is one inverse.  Forming f exact rows of ``Uᴴ V`` costs 8 f n²
#: real operations against ~11 n³ for the complex inverse, so half the states is still well
#: below the inverse (a quarter made the 5-coach train with derived left vectors, 245 of
#: 1 020 rows in clusters of ≤ 10, flag 280 rows and invert V: 0.34 s against 0.02 s)
_CLUSTER_SHARE = 0.5
#: Couplings of ``Uᴴ V`` (relative to the row's diagonal entry) up to which they are removed by
#: ``_REFINE_STEPS`` steps of iterative refinement of ``V⁻¹ B`` instead of a block inverse: with
#: ``W V = I + E`` the steps leave ``‖E‖^(steps+1)``, and ``‖E‖ ≤ ‖E‖_F ≤ √n · 10 · 1e-6`` (the
#: probes underestimate a row by 10× with probability below 1e-8) is 3.2e-4 at 1 000 states,
#: so ``‖E‖⁴ ≈ 1e-14`` stays below ``_BIORTH_TOL``.  Left vectors derived from the right ones
#: (companion form) are biorthogonal to ~1e-11 only where geev's reach 1e-13 (7e-12 on the
#: 1 080-state random model: without this, 354 of its 1 080 rows were coupled and V was
#: inverted), and on the 5-coach train 245 rows have couplings above 1e-9, 134 above 1e-6
#: (geev's vectors: 120 rows in clusters).
_WEAK_COUPLING = 1e-6
_REFINE_STEPS = 3


class _PackedVectors:
    """Left and right eigenvectors of a real matrix kept in LAPACK geev's real packing (see
    :func:`railrig.equations.companion.eig_packed`), with the products the modal route needs
    taken over the packed real columns — no complex n × n copy: the vectors of a conjugate
    pair are conjugate, so ``v y₁ + v̄ y₂ = (Re v)(y₁ + y₂) + (Im v) i(y₁ − y₂)`` and, for
    ``u = a + i b``, ``uᴴ R = aᵀR − i bᵀR`` and ``ūᴴ R = aᵀR + i bᵀR``: one real product (4
    real operations per entry) instead of a complex one (8).  The complex matrices ``U`` and
    ``V`` are formed when first asked for (clusters of coupled vectors, ``V⁻¹`` formed, the
    time-response basis)."""

    def __init__(self, wi: np.ndarray, vl: np.ndarray, vr: np.ndarray):
        self.wi, self.vl, self.vr = wi, vl, vr
        self.first = np.flatnonzero(wi > 0)
        self.second = self.first + 1
        self.real = np.flatnonzero(wi == 0)

    @functools.cached_property
    def U(self) -> np.ndarray:
        """The complex left vectors (columns), n × n."""
        return expand_packed(self.wi, self.vl)

    @functools.cached_property
    def V(self) -> np.ndarray:
        """The complex right vectors (columns), n × n."""
        return expand_packed(self.wi, self.vr)

    def dots(self) -> np.ndarray:
        """``diag(Uᴴ V)``: for ``u = a + i b``, ``v = c + i d`` of a pair ``uᴴ v = aᵀc + bᵀd
        + i (aᵀd − bᵀc)``, its conjugate for the second member."""
        vl, vr, f, g = self.vl, self.vr, self.first, self.second
        d = np.einsum("ij,ij->j", vl, vr).astype(complex)
        if len(f):
            cross = np.einsum("ij,ij->j", vl[:, f], vr[:, g]) - np.einsum(
                "ij,ij->j", vl[:, g], vr[:, f])
            d[f] = d[f] + d[g] + 1j * cross
            d[g] = d[f].conj()
        return d

    def right(self, Y: np.ndarray) -> np.ndarray:
        """``V Y`` for a complex Y (n, N)."""
        f, g = self.first, self.second
        coef = np.array(Y, dtype=complex, order="C")
        a, b = coef[f], coef[g]
        coef[f] = a + b
        coef[g] = 1j * (a - b)
        out = np.empty((self.vr.shape[0], coef.shape[1]), dtype=complex)
        np.matmul(self.vr, coef.view(np.float64), out=out.view(np.float64))
        return out

    def left(self, R: np.ndarray) -> np.ndarray:
        """``Uᴴ R`` for a real or complex R (n, N)."""
        f, g = self.first, self.second
        if np.iscomplexobj(R):
            Rc = np.ascontiguousarray(R)
            P = np.empty((self.vl.shape[1], Rc.shape[1]), dtype=complex)
            np.matmul(self.vl.T, Rc.view(np.float64), out=P.view(np.float64))
        else:
            P = (self.vl.T @ R).astype(complex)
        a, b = P[f], 1j * P[g]
        P[f] = a - b
        P[g] = a + b
        return P

    def times_real(self, R: np.ndarray) -> np.ndarray:
        """``R V`` for a real R (k, n)."""
        P = (R @ self.vr).astype(complex)
        f, g = self.first, self.second
        P[:, f] += 1j * P[:, g]
        P[:, g] = P[:, f].conj()
        return P

    def _parts(self, columns: np.ndarray):
        """For the given columns: the column of the real part, whether it is a member of a
        pair, and the sign of its imaginary part (−1 for the second member)."""
        columns = np.asarray(columns, dtype=int)
        second = np.isin(columns, self.second)
        pair = second | np.isin(columns, self.first)
        return np.where(second, columns - 1, columns), pair, np.where(second, -1.0, 1.0)

    def columns(self, packed: np.ndarray, columns: np.ndarray) -> np.ndarray:
        """The complex vectors (of ``packed``, ``vl`` or ``vr``) at the given columns."""
        re, pair, sign = self._parts(columns)
        out = packed[:, re].astype(complex)
        out[:, pair] += 1j * (sign[pair] * packed[:, re[pair] + 1])
        return out

    def abs_halves(self) -> tuple[np.ndarray, np.ndarray]:
        """``(columns, |V|)``: the first members of the pairs and the real eigenvalues, and
        the entrywise moduli of their vectors, real (n, len(columns)) C-ordered (``|v̄| =
        |v|``: the second members need no column of their own)."""
        vt = self.vr.T                             # C-ordered rows: the packed columns
        nf = len(self.first)
        out = np.empty((nf + len(self.real), vt.shape[1]))
        a, b = vt[self.first], vt[self.second]
        np.multiply(a, a, out=out[:nf])
        out[:nf] += b * b
        np.sqrt(out[:nf], out=out[:nf])
        np.abs(vt[self.real], out=out[nf:])
        return np.concatenate([self.first, self.real]), np.ascontiguousarray(out.T)

    def left_rows_times_v(self, rows: np.ndarray) -> np.ndarray:
        """The rows ``rows`` of ``Uᴴ V``, (len(rows), n): ``(U_Jᴴ V)ᵀ = Vᵀ conj(U_J)``, with
        ``v = c ± i d`` for the two members of a pair, ``vᵀ X = cᵀX ± i dᵀX``."""
        X = np.ascontiguousarray(self.columns(self.vl, rows).conj())
        P = np.empty((self.vr.shape[1], X.shape[1]), dtype=complex)
        np.matmul(self.vr.T, X.view(np.float64), out=P.view(np.float64))
        f, g = self.first, self.second
        a, b = P[f], 1j * P[g]
        P[f] = a + b
        P[g] = a - b
        return P.T


def _left_inverse(vectors: _PackedVectors, lam: np.ndarray):
    """The rows of ``V⁻¹`` from the unit left vectors ``U`` and right vectors ``V`` of one
    eigendecomposition (``vectors``: LAPACK's packing, see :class:`_PackedVectors`).

    For distinct eigenvalues ``Uᴴ V`` is diagonal, and the rows of ``V⁻¹`` are ``uₖᴴ/(uₖᴴ
    vₖ)`` (Golub & Van Loan, Matrix Computations, 4th ed., §7.2).  Inside the eigenspace of a
    repeated (or numerically repeated) eigenvalue — identical coaches of a train, symmetric
    halves of a vehicle — LAPACK's left and right vectors are not biorthogonal.  Where ``Uᴴ V``
    is block diagonal with blocks ``G_JJ`` on clusters ``J`` of indices, ``V⁻¹ = G⁻¹ Uᴴ`` has
    the rows ``G_JJ⁻¹ U_Jᴴ`` on each cluster.

    The off-diagonal part of ``Uᴴ V`` is not formed (a complex n × n product, about a fifth
    of the eigendecomposition at 1 000 states): its row norms are estimated by
    ``_BIORTH_PROBES`` complex Gaussian probes, ``y = Uᴴ (V z) − diag(Uᴴ V) z`` (``E|yᵢ|² =
    Σⱼ≠ᵢ |gᵢⱼ|²``, so a row whose largest off-diagonal entry exceeds ten times the tolerance
    escapes all four probes with probability below 1e-8), and only the flagged rows are formed
    exactly.

    Couplings up to ``_WEAK_COUPLING`` of the row are left to iterative refinement of the
    products with ``V⁻¹`` (``x ← x + W (b − V x)`` from ``x = W b``, ``W`` the
    scaled left vectors and cluster rows; Higham, Accuracy and Stability of Numerical
    Algorithms, 2nd ed., SIAM 2002, §12.1): only rows with a larger coupling go to clusters.

    With the eigenvalues ``lam`` in LAPACK's order (a conjugate pair in adjacent columns, the
    vectors conjugate), the exact rows are formed for one member of each pair: ``G_k̄j =
    conj(G_k j̄)`` (``u_k̄ = ū_k``, ``v_j̄ = v̄_j``), half the product.

    Returns ``(dots, clusters, None, refine)`` with ``dots = diag(Uᴴ V)``, ``clusters`` a list
    of ``(J, G_JJ⁻¹)`` and ``refine`` True when couplings are left to the refinement step;
    ``(dots, [], V⁻¹, False)`` when the clusters are too large (one inverse); or ``None`` when
    ``V`` is singular."""
    n = vectors.vr.shape[0]
    dots = vectors.dots()                                                  # uₖᴴ vₖ
    Z = _probe_vectors(n)
    Y = vectors.left(vectors.right(Z)) - dots[:, None] * Z                 # Uᴴ V z − diag z
    # the rounding of a computed dot product of two unit vectors is below n·eps (Higham,
    # Accuracy and Stability of Numerical Algorithms, 2nd ed., 2002, §3.1): couplings under it
    # cannot be resolved and are not chased
    limit = _BIORTH_TOL * np.abs(dots) + n * np.finfo(float).eps
    ymax = np.abs(Y).max(axis=1)
    if np.all(ymax <= limit):
        return dots, [], None, False
    strong = _WEAK_COUPLING * np.abs(dots) + n * np.finfo(float).eps
    flagged = np.flatnonzero(~(ymax <= strong))
    if not len(flagged):
        return dots, [], None, True
    if len(flagged) <= _CLUSTER_SHARE * n:
        G = _exact_rows(vectors, flagged, lam)
        G[np.arange(len(flagged)), flagged] = 0.0
        rows, cols = np.nonzero(~(np.abs(G) <= strong[flagged, None]))
        import scipy.sparse as sp
        from scipy.sparse.csgraph import connected_components

        graph = sp.coo_matrix((np.ones(len(rows)), (flagged[rows], cols)), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        members = np.unique(np.concatenate([flagged[rows], cols]))
        groups = [np.flatnonzero(label == c) for c in np.unique(label[members])]
        if sum(len(J) for J in groups) <= _CLUSTER_SHARE * n:
            clusters = []
            for J in groups:
                # rows of J outside ``flagged`` passed the probe: their couplings outside J
                # are below the tolerance, so G restricted to J is the whole coupling
                GJ = vectors.columns(vectors.vl, J).conj().T @ vectors.columns(vectors.vr, J)
                try:
                    clusters.append((J, np.linalg.inv(GJ)))
                except np.linalg.LinAlgError:
                    return None
            return dots, clusters, None, True
    try:
        return dots, [], np.linalg.inv(vectors.V), False
    except np.linalg.LinAlgError:
        return None


def _exact_rows(vectors: _PackedVectors, rows: np.ndarray,
                lam: np.ndarray | None) -> np.ndarray:
    """The rows ``rows`` of ``Uᴴ V``; for the second member of a conjugate pair (LAPACK's
    adjacent order, checked on ``lam``) from the first one's row, ``G_k̄ = conj(G_k)[perm]``
    with ``perm`` swapping the members of every pair."""
    n = vectors.vr.shape[0]
    if lam is not None and len(lam) == n:
        first = np.flatnonzero(lam.imag > 0)
        if len(first) and first[-1] + 1 < n and np.array_equal(lam[first + 1],
                                                                 lam[first].conj()):
            perm = np.arange(n)
            perm[first], perm[first + 1] = first + 1, first
            base = np.union1d(rows[lam[rows].imag >= 0], perm[rows[lam[rows].imag < 0]])
            Gb = vectors.left_rows_times_v(base)
            G = np.empty((len(rows), n), dtype=complex)
            at = np.searchsorted(base, np.where(lam[rows].imag >= 0, rows, perm[rows]))
            own = lam[rows].imag >= 0
            G[own] = Gb[at[own]]
            if (~own).any():
                G[~own] = Gb[at[~own]][:, perm].conj()
            return G
    return vectors.left_rows_times_v(rows)


@functools.lru_cache(maxsize=8)
def _probe_vectors(n: int) -> np.ndarray:
    """``_BIORTH_PROBES`` fixed complex Gaussian vectors of length n (seeded: reproducible)."""
    rng = np.random.default_rng(20261217)
    Z = rng.standard_normal((n, _BIORTH_PROBES)) + 1j * rng.standard_normal(
        (n, _BIORTH_PROBES))
    Z /= np.sqrt(2.0)
    Z.setflags(write=False)
    return Z


class ModalForm:
    """``A = S diag(T11, V Λ V⁻¹) S⁻¹``: eigenvalues with ill-conditioned eigenvectors
    (condition ``κ_k = ‖w_k‖‖v_k‖ > EIGEN_CONDITION_LIMIT``: rigid-body Jordan pairs, nearly
    defective pairs) are split off into a small real block ``T11`` by an ordered real Schur form
    and a Sylvester equation (Golub & Van Loan, Matrix Computations, 4th ed., §7.6.3); the rest
    is diagonalised.  ``ok`` is False when that fails (then use the Schur route).

    ``limit`` is the condition number above which an eigenvalue goes to the block and
    ``max_block`` the largest block accepted.  The time-response recursion
    (:mod:`railrig.analysis.timeresp`) uses the same split through ``lam``, ``Vx``, ``Wx`` (the
    diagonal part in the coordinates of ``sys_``), ``T11``, ``Sr`` and ``Sinv_r``.

    ``companion`` (:func:`railrig.equations.companion.companion_form` of the model's state
    matrix, with the balancing that made ``sys_`` from it) lets geev compute the right
    eigenvectors only; the left ones follow from them (see :func:`modal_form`)."""

    def __init__(self, sys_: StateSpace, limit: float = EIGEN_CONDITION_LIMIT,
                 max_block: int = 12, companion: CompanionForm | None = None,
                 sparse_a=None):
        self.ok = False
        A = sys_.A
        self.A, self.B, self.C = A, sys_.B, sys_.C
        if sparse_a is not None:
            self._A_op = sparse_a     # the CSR copy of A the caller made (_state_matrix)
        self.q = 0
        # One eigendecomposition with left and right vectors (LAPACK geev): the rows of V⁻¹
        # are the left vectors scaled by 1/(uₖᴴ vₖ), and the eigenvalue condition numbers are
        # κₖ = 1/|uₖᴴ vₖ| for unit vectors (Golub & Van Loan, Matrix Computations, 4th ed.,
        # §7.2), so no inverse of V and no Schur form is needed unless some κₖ exceeds the
        # limit (measured on the 1 080-state random model: 1.3 eig against 2.7 eig for the
        # Schur form + eig(T) + inv(V) of before).
        # With ``companion`` (the state matrix is the companion form of symmetric M, C, K;
        # railrig.equations.companion) geev computes the right vectors only and the left ones
        # are derived from them.
        packed = eig_packed(A, companion)
        if packed is None:
            return
        wr, wi, vl, vr = packed
        lam = wr + 1j * wi
        # the vectors stay in LAPACK's real packing: the products below run over its real
        # columns, and the complex U, V are formed only where needed (:class:`_PackedVectors`)
        self._vectors = vectors = _PackedVectors(wi, vl, vr)
        inverse = _left_inverse(vectors, lam)
        if inverse is None:
            return
        dots, clusters, WT, refine = inverse
        self._dots, self._clusters, self._refine = dots, clusters, refine
        if WT is None:
            # κₖ = ‖wₖ‖ ‖vₖ‖ with unit uₖ, vₖ: 1/|uₖᴴ vₖ| outside the clusters
            with np.errstate(divide="ignore", over="ignore"):
                kappa = 1.0 / np.abs(dots)
            for J, Ginv in clusters:
                kappa[J] = np.linalg.norm(Ginv @ vectors.columns(vl, J).conj().T, axis=1)
        else:
            self._Wx = WT
            with np.errstate(over="ignore", invalid="ignore"):
                # the Jordan pair of a free rigid-body mode has κ → ∞ (overflow to inf): it
                # is split off below like any κ > limit, so the overflow is expected
                kappa = np.linalg.norm(WT, axis=1) * np.linalg.norm(vectors.V, axis=0)
        bad = ~(kappa <= limit)
        q = int(bad.sum())
        self.q = q
        self.kappa = kappa
        if q == 0:
            self.lam, self.CV = lam, vectors.times_real(sys_.C)
            self.WB = self._left_times(sys_.B, refine=True)
            self._diagonal_is_a = True        # Vx is V itself (formed when first asked for)
            self.kappa_modes = kappa
            self.ok = True
            return
        if q > max_block or q == len(lam):
            return  # too large a block to solve per frequency, or nothing left to diagonalise

        # the ill-conditioned part: one real Schur form A = Z T Zᵀ (LAPACK gees), its blocks of
        # the ill-conditioned eigenvalues moved to the top (LAPACK trsen)
        T, Z = sla.schur(A, output="real")
        if not np.all(np.isfinite(T)):
            return
        lam_bad, lam_good = lam[bad], lam[~bad]
        gap = float(np.min(np.abs(lam_bad[:, None] - lam_good[None, :]))) if len(lam_good) else 1.0
        diag = _schur_eigenvalues(T)
        select = (np.min(np.abs(diag[:, None] - lam_bad[None, :]), axis=1) < 0.5 * gap)
        Ts, Zs, _, _, sdim, _, _, info = sla.lapack.dtrsen(
            select.astype(np.int32), T, Z, job="N")
        if info != 0 or sdim != q:
            return
        T11, T12, T22 = Ts[:q, :q], Ts[:q, q:], Ts[q:, q:]
        # T11 X − X T22 = −T12, both blocks already quasi-triangular: LAPACK trsyl directly
        # (scipy's solve_sylvester would compute two more Schur forms)
        X, scale, info = sla.lapack.dtrsyl(T11, T22, -T12, isgn=-1)
        if info < 0 or not np.all(np.isfinite(X)) or scale == 0:
            return
        X = X / scale
        ZB = Zs.T @ sys_.B
        CZ = sys_.C @ Zs
        # S = Z [[I, X], [0, I]],  S⁻¹ = [[I, −X], [0, I]] Zᵀ
        Br = ZB[:q] - X @ ZB[q:]
        Cr = CZ[:, :q]
        Cd = CZ[:, :q] @ X + CZ[:, q:]
        # the well-conditioned part: the eigenvectors of T22 (quasi-triangular already, so
        # about a quarter of the cost of geev on A), taken back through S = Z [[I, X], [0, I]]
        P = Zs[:, :q] @ X + Zs[:, q:]                    # S restricted to the diagonal part
        lam2, V2 = np.linalg.eig(T22)
        try:
            W2 = np.linalg.inv(V2)
        except np.linalg.LinAlgError:
            return
        k2 = np.linalg.norm(W2, axis=1) * np.linalg.norm(V2, axis=0)
        if not np.all(np.isfinite(k2)) or np.max(k2, initial=0.0) > limit:
            return
        self.lam, self.CV, self.WB = lam2, _rc(Cd, V2), _cr(W2, ZB[q:])
        self.kappa_modes = k2
        self.T11, self.Br, self.Cr = T11, Br, Cr
        # the same maps in state coordinates, for residual refinement
        self.Vx = _rc(P, V2)
        self._Wx = _cr(W2, Zs[:, q:].T)
        self.Sr = Zs[:, :q]
        self.Sinv_r = Zs[:, :q].T - X @ Zs[:, q:].T
        self.ok = True

    @property
    def _VL(self) -> np.ndarray:
        """The complex unit left vectors of the eigendecomposition (columns)."""
        return self._vectors.U

    @property
    def _VR(self) -> np.ndarray:
        """The complex unit right vectors of the eigendecomposition (columns)."""
        return self._vectors.V

    @property
    def Vx(self) -> np.ndarray:
        """The right eigenvectors of the diagonal part in the coordinates of the system
        (columns; formed when first asked for where they are those of A itself)."""
        if "_Vx" not in self.__dict__ and getattr(self, "_diagonal_is_a", False):
            self._Vx = self._vectors.V
        return self._Vx

    @Vx.setter
    def Vx(self, value: np.ndarray) -> None:
        self._Vx = value

    @property
    def Wx(self) -> np.ndarray:
        """The rows of ``V⁻¹`` of the diagonal part in the coordinates of the system
        (formed when first asked for: the modal sum itself needs only ``V⁻¹ B``)."""
        if not hasattr(self, "_Wx"):
            WT = self._VL.conj().T / self._dots[:, None]
            for J, Ginv in self._clusters:
                WT[J] = Ginv @ self._VL[:, J].conj().T
            if self._refine:
                # Newton–Schulz steps W ← W + W (I − V W) (the error squares at each step),
                # as accurate as the refinement of _left_times after two
                for _ in range(2):
                    E = -(self._VR @ WT)
                    E[np.diag_indices_from(E)] += 1.0
                    WT = WT + WT @ E
            self._Wx = WT
        return self._Wx

    def _left_times(self, R: np.ndarray, refine: bool = False) -> np.ndarray:
        """``V⁻¹ R`` for a real or complex R (n, k) of the diagonal part, without forming
        ``V⁻¹`` (``Uᴴ R = (Rᴴ U)ᴴ`` scaled by the rows, then the clusters: the product of
        ``V⁻¹`` itself, without its n × n complex copy and division).

        With ``refine``, and couplings of ``Uᴴ V`` left to it (:func:`_left_inverse`),
        ``_REFINE_STEPS`` steps of iterative refinement ``x ← x + W (R − V x)``: for ``V⁻¹ B``
        of the modal sum.
        The refinement's own correction ``V⁻¹ R`` of a small residual needs no more than
        ``W R`` (its error is ``E`` times a correction that is itself small)."""
        out = self._left_plain(R)
        if refine and self._refine and not hasattr(self, "_Wx"):
            Rc = R if np.iscomplexobj(R) else R.astype(complex)
            for _ in range(_REFINE_STEPS):
                out += self._left_plain(Rc - self._vectors.right(out))
        return out

    def _left_plain(self, R: np.ndarray) -> np.ndarray:
        complex_r = np.iscomplexobj(R)
        if hasattr(self, "_Wx"):
            return self._Wx @ R if complex_r else _cr(self._Wx, R)
        UR = self._vectors.left(R)                                      # Uᴴ R, (n, k)
        out = UR / self._dots[:, None]
        for J, Ginv in self._clusters:
            out[J] = Ginv @ UR[J]
        return out

    #: split-off blocks up to this order are folded into the GEMM of the modal sum as q²
    #: extra rank-one terms (cheaper than a separate pass while q² ≪ 2r)
    _FOLD_MAX = 4

    def _pairs(self):
        """Residues of the conjugate pairs as real matrices, or ``None`` if the eigenvalues
        do not come in exact conjugate pairs (LAPACK returns them so for real A).

        Returns ``(lam, is_real, KK)`` with ``KK`` the (p·m, 2r [+ q²]) real left factor of
        the GEMM in :meth:`evaluate_pm`: columns Re K_k, then Im K_k, then (for a split-off
        block of order q ≤ ``_FOLD_MAX``) the rank-one terms ``c_a b_b`` of
        ``C_r (sI − T11)⁻¹ B_r = Σ_ab [(sI − T11)⁻¹]_ab c_a b_b``."""
        if hasattr(self, "_pair_cache"):
            return self._pair_cache
        lam, CV, WB = self.lam, self.CV, self.WB
        pos, neg, real = lam.imag > 0, lam.imag < 0, lam.imag == 0
        self._pair_cache = None
        if pos.sum() == neg.sum() and np.allclose(np.sort_complex(lam[pos]),
                                                  np.sort_complex(np.conj(lam[neg]))):
            keep = pos | real
            K = CV.T[keep][:, :, None] * WB[keep][:, None, :]          # (r, p, m) residues
            K = K.reshape(int(keep.sum()), -1)
            # a pair contributes K/(s − λ) + K̄/(s − λ̄) = (g₁ + g₂) Re K + i (g₁ − g₂) Im K;
            # a real eigenvalue K/(s − λ) with K real
            KK = np.vstack([K.real, K.imag])                               # (2r, p·m)
            # Residue entries below 1e-20 of the largest are four orders under the rounding
            # that every route (a dense solve included) makes in every channel: set them to
            # zero.  Such entries (modes the inputs cannot excite or the outputs cannot see,
            # ~1e-31 of the largest on the coach) also made the GEMM 2× slower (measured).
            KK[np.abs(KK) < 1e-20 * np.abs(KK).max(initial=0.0)] = 0.0
            # modes with no residue left in any channel drop out of the sum (12 of 86 GEMM
            # rows on the coach: modes that the inputs cannot excite or no output sees)
            r = len(K)
            used = KK[:r].any(axis=1) | KK[r:].any(axis=1)
            KK = KK[np.concatenate([used, used])]
            keep[keep] = used
            if 0 < self.q <= self._FOLD_MAX:
                q = self.q
                fold = (self.Cr.T[:, None, :, None] * self.Br[None, :, None, :])  # (a, b, p, m)
                KK = np.vstack([KK, fold.reshape(q * q, -1)])
            # stored as the contiguous (p·m, 2r [+ q²]) left factor of the GEMM below:
            # numpy's matmul with a transposed view of it measured 1.7× slower
            self._pair_cache = (lam[keep], real[keep], np.ascontiguousarray(KK.T))
        return self._pair_cache

    def evaluate_pm(self, s: np.ndarray) -> np.ndarray | None:
        """(p·m, F) by one real GEMM over conjugate pairs (half the flops of a complex GEMM;
        the result comes out in the (output, input, frequency) layout), or ``None``."""
        pairs = self._pairs()
        if pairs is None:
            return None
        lam, is_real, KK = pairs
        F, r, q = len(s), len(lam), self.q
        chunk = max(16, _PM_CHUNK_ELEMENTS // max(2 * r, 1))
        if F > chunk:
            # blocks of frequencies whose coefficients stay in cache (one pass over 2 000
            # frequencies at once wrote 50 MB of temporaries at 1 000 states)
            out = np.empty((KK.shape[0], F), dtype=complex)
            for a in range(0, F, chunk):
                out[:, a:a + chunk] = self.evaluate_pm(s[a:a + chunk])
            return out
        folded = 0 < q <= self._FOLD_MAX
        coef = np.empty((2 * r + (q * q if folded else 0), F), dtype=complex)
        # λ = a + ib: g₁ + g₂ = 2(s − a)/d and i(g₁ − g₂) = −2b/d with d = (s − λ)(s − λ̄),
        # one complex division per pair instead of two; a real λ (b = 0) gives 1/(s − a), 0
        a, b = lam.real[:, None], lam.imag[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            sa = s[None, :] - a                                           # (r, F)
            inv_d = sa * sa                        # in place from here: fewer temporaries
            inv_d += b * b
            np.reciprocal(inv_d, out=inv_d)
        np.multiply(inv_d, -2.0 * b, out=coef[r:2 * r])
        np.multiply(sa, inv_d, out=coef[:r])
        coef[:r] *= np.where(is_real, 1.0, 2.0)[:, None]
        if folded:
            with np.errstate(divide="ignore", invalid="ignore"):
                if q == 2:
                    # the usual case (a rigid-body Jordan pair): the 2×2 inverse in closed
                    # form, (sI − T)⁻¹ = [[s − t22, t12], [t21, s − t11]] / det
                    (t11, t12), (t21, t22) = self.T11
                    det = 1.0 / ((s - t11) * (s - t22) - t12 * t21)             # (F,)
                    coef[2 * r], coef[2 * r + 1] = (s - t22) * det, t12 * det
                    coef[2 * r + 2], coef[2 * r + 3] = t21 * det, (s - t11) * det
                else:
                    Mq = s[:, None, None] * np.eye(q)[None] - self.T11[None]    # (F, q, q)
                    coef[2 * r:] = np.linalg.inv(Mq).reshape(F, q * q).T
        # viewed as real, the complex coefficients are (rows, 2F) with (re, im) of each
        # frequency side by side, and the real product lands in the memory layout of the
        # complex (p·m, F) result: one real GEMM straight into the output, no copies
        out = np.empty((KK.shape[0], F), dtype=complex)
        np.matmul(KK, coef.view(np.float64), out=out.view(np.float64))
        if q and not folded:
            # a larger split-off block: C_r (sI − T11)⁻¹ B_r, solved per frequency
            m = self.WB.shape[1]
            Mq = s[:, None, None] * np.eye(q)[None] - self.T11[None]    # (F, q, q)
            with np.errstate(divide="ignore", invalid="ignore"):
                Xq = np.linalg.solve(Mq, np.broadcast_to(self.Br, (F, q, m)))
            # (p, q) @ (q, m·F) → (p, m, F)
            add = self.Cr @ Xq.transpose(1, 2, 0).reshape(q, m * F)
            out += add.reshape(self.Cr.shape[0] * m, F)
        return out

    def evaluate(self, s: np.ndarray) -> np.ndarray:
        """(F, p, m)."""
        fast = self.evaluate_pm(s) if len(s) * self.CV.shape[0] * self.WB.shape[1] * len(
            self.lam) <= 4 * _RESIDUE_ELEMENTS * 10 else None
        if fast is not None:
            p, m = self.CV.shape[0], self.WB.shape[1]
            return np.transpose(fast.reshape(p, m, len(s)), (2, 0, 1))
        CV, WB, lam = self.CV, self.WB, self.lam
        p, m, n = CV.shape[0], WB.shape[1], len(lam)
        out = np.empty((len(s), p, m), dtype=complex)
        chunk = max(1, _CHUNK_ELEMENTS // max(1, n * max(p, m)))
        # residues K_k = (C v_k)(w_k B) as one (n, p·m) matrix: H(s) = Σ_k K_k / (s − λ_k) is
        # then a single GEMM per chunk of frequencies (batched small products are slow)
        residues = None
        if n * p * m <= _RESIDUE_ELEMENTS:
            residues = (CV.T[:, :, None] * WB[:, None, :]).reshape(n, p * m)
        with np.errstate(divide="ignore", invalid="ignore"):
            for a in range(0, len(s), chunk):
                g = 1.0 / (s[a:a + chunk, None] - lam[None, :])          # (f, n)
                if residues is not None:
                    out[a:a + chunk] = (g @ residues).reshape(-1, p, m)
                elif p <= m:
                    out[a:a + chunk] = (CV[None, :, :] * g[:, None, :]) @ WB
                else:
                    out[a:a + chunk] = CV @ (g[:, :, None] * WB[None, :, :])
            if self.q:
                q = self.q
                eye = np.eye(q)
                Mq = s[:, None, None] * eye[None] - self.T11[None]        # (F, q, q)
                X = np.linalg.solve(Mq, np.broadcast_to(self.Br, (len(s), q, m)))
                # (F, q, m) → C_r X as one product (batched small products are slow)
                F_ = len(s)
                out += (self.Cr @ X.transpose(1, 0, 2).reshape(q, F_ * m)).reshape(
                    p, F_, m).transpose(1, 0, 2)
        return out


    def _state_matrix(self):
        """``A`` for products with vectors: scipy.sparse CSR when at most a quarter of its
        entries are non-zero (mechanical state matrices: 0.5–6 % on the benchmark families;
        :func:`railrig.equations.sparsity.sparse_copy`)."""
        if not hasattr(self, "_A_op"):
            S = sparse_copy(self.A)
            self._A_op = self.A if S is None else S
        return self._A_op

    def evaluate_refined(self, s: np.ndarray, W: np.ndarray | None = None,
                         scale: np.ndarray | None = None) -> np.ndarray:
        """(F, p, k) after residual refinement in the original coordinates: ``X₁ = X₀ + (sI −
        A)⁻¹ (B − (sI − A) X₀)`` (Golub & Van Loan §3.5.3); the residual uses A itself, which
        removes the error of the eigenvector factors to first order.  ``W`` (m, k) combines
        the input columns (``B W`` instead of ``B``; all columns when ``None``).

        ``X₀ = V diag(1/(s − λ)) (V⁻¹ B W)`` reuses ``V⁻¹ B`` of the modal sum, and the
        correction is taken straight to the outputs, ``C (sI − A)⁻¹ R = (C V) diag(1/(s − λ))
        (V⁻¹ R)`` (plus the split-off block in both): two n × n products per frequency and
        column, and a sparse product with A for the residual.  The iterates are kept in modal
        coordinates, ``X_j = V Y_j`` (``+ S_r Z_j`` for the split-off block), so a further
        step is the same two products.

        Without ``scale`` one step is taken (the probes: its change measures the plain sum's
        error).  With ``scale`` (p,), the output scales of :meth:`_scales`, the steps go on at
        each frequency while the last one changed an output by more than ``REFINE_TOL / 10``
        of its scale and at most half the change of the step before (iterative refinement
        converges linearly, by the relative error of the approximate inverse: next to a
        nearly undamped pole one step may not be enough — measured 8e-9 → 1.1e-9 → 4e-10 of
        the output's largest |H| on a coach on the servo-hydraulic stand, 1 mHz from its 1 Hz
        mode, ζ = 1.3e-4), at most ``REFINE_STEPS`` steps; where they stall above that level,
        :meth:`_direct` solves the frequency instead."""
        WB = self.WB if W is None else self.WB @ W                       # (r, k)
        Bw = self.B if W is None else self.B @ W                         # (n, k)
        n, k = Bw.shape
        p, r, q = self.C.shape[0], len(self.lam), self.q
        if q:
            Br = self.Br if W is None else self.Br @ W                   # (q, k)
        A = self._state_matrix()
        steps = 1 if scale is None else REFINE_STEPS
        out = np.empty((len(s), p, k), dtype=complex)
        stalled: list[int] = []
        chunk = max(1, _CHUNK_ELEMENTS // max(1, n * k * 2))
        with np.errstate(divide="ignore", invalid="ignore"):
            for a in range(0, len(s), chunk):
                sc = s[a:a + chunk]
                f = len(sc)
                g = (1.0 / (sc[:, None] - self.lam[None, :])).T[:, :, None]   # (r, f, 1)
                Y = g * WB[:, None, :]                                        # (r, f, k)
                H = (self.CV @ Y.reshape(r, f * k)).reshape(p, f, k)
                if q:
                    Mq = sc[:, None, None] * np.eye(q)[None] - self.T11[None]  # (f, q, q)
                    Z = np.linalg.solve(Mq, np.broadcast_to(Br, (f, q, k))).transpose(1, 0, 2)
                    H += (self.Cr @ Z.reshape(q, f * k)).reshape(p, f, k)
                live = np.arange(f)           # the frequencies of the chunk still refined
                last = np.full(f, np.inf)
                for _ in range(steps):
                    at = slice(None) if len(live) == f else live      # no copies for all
                    dH, dY, dZ = self._refinement_step(A, Bw, sc[at], g[:, at], Y[:, at],
                                                       Z[:, at] if q else None,
                                                       Mq[at] if q else None)
                    H[:, at] += dH
                    Y[:, at] += dY
                    if q:
                        Z[:, at] += dZ
                    if scale is None:
                        break
                    change = (np.abs(dH) / scale[:, None, None]).max(axis=(0, 2))   # (f,)
                    going = (change > REFINE_TOL / 10) & (change <= 0.5 * last[live])
                    last[live] = change
                    live = live[going]
                    if not len(live):
                        break
                out[a:a + f] = H.transpose(1, 0, 2)
                if scale is not None:
                    # where the steps stalled above the tolerance the modal factors are too
                    # inaccurate to converge: a direct solve there (below)
                    stalled.extend((a + np.flatnonzero(last > REFINE_TOL / 10)).tolist())
        if scale is not None:
            # the indices into ``s`` solved directly (for inspection and the route's reason)
            self.direct = np.asarray(stalled, dtype=int)
        if stalled:
            out[stalled] = self._direct(s[stalled], Bw)
        return out

    def _direct(self, s: np.ndarray, Bw: np.ndarray) -> np.ndarray:
        """(F, p, k): ``C (sI − A)⁻¹ B W`` by one dense LU factorisation per frequency and
        iterative refinement with residuals in extended precision (``numpy.clongdouble``,
        64-bit significand on x86-64), the accuracy fallback of :meth:`evaluate_refined` —
        about the cost of a dense solve per frequency (the residual products are sparse when A
        is), at the frequencies where the refinement by the modal factors stalls.

        Residuals in working precision would leave the error of a dense solve itself, which
        next to a nearly undamped pole is 4e-10–1e-9 of the output's largest |H| (0.3 mHz from
        the coach's 1.05 Hz mode, depending on the BLAS kernels); with extended-precision
        residuals the iteration converges to the working precision whenever ``cond · eps``
        is well below 1 (Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed.,
        SIAM 2002, §12.1, Thm. 12.1).  ``DIRECT_STEPS`` steps, fewer once a correction is below
        the rounding of the solution."""
        n = self.A.shape[0]
        ld = np.clongdouble
        out = np.empty((len(s), self.C.shape[0], Bw.shape[1]), dtype=complex)
        B_ld, C_ld = (np.asarray(X).astype(ld) for X in (Bw, self.C))
        # A in real extended precision, sparse when A is (_state_matrix: 3 ms a residual at
        # 996 states against 28 ms dense, and 85 ms for the complex LU itself), so the
        # fallback costs about one dense solve per frequency
        A_ld = self._state_matrix().astype(np.longdouble)
        minus_a = -self.A.astype(complex)
        for j, sj in enumerate(s):
            M = minus_a.copy()
            M[np.diag_indices(n)] += sj
            lu = sla.lu_factor(M, check_finite=False)
            X = sla.lu_solve(lu, Bw, check_finite=False).astype(ld)
            for _ in range(DIRECT_STEPS):
                R = B_ld - (ld(complex(sj)) * X - A_ld @ X)
                dX = sla.lu_solve(lu, R.astype(complex), check_finite=False)
                X += dX.astype(ld)
                if np.abs(dX).max(initial=0.0) <= _EPS * float(np.abs(X).max(initial=0.0)):
                    break
            out[j] = (C_ld @ X).astype(complex)
        return out

    def _refinement_step(self, A, Bw: np.ndarray, sc: np.ndarray, g: np.ndarray,
                         Y: np.ndarray, Z: np.ndarray | None, Mq: np.ndarray | None):
        """One refinement step at the frequencies ``sc`` (f,) from the iterate ``X = V Y (+
        S_r Z)``, ``Y`` (r, f, k), ``Z`` (q, f, k): ``(dH, dY, dZ)``, the change of the
        outputs (p, f, k) and of the modal coordinates, from ``R = B W − (sI − A) X``.
        ``g`` (r, f, 1) holds ``1/(s − λ)``, ``Mq`` (f, q, q) ``sI − T11``."""
        r, f, k = Y.shape
        n, p = Bw.shape[0], self.C.shape[0]
        X = self._right_times(Y.reshape(r, f * k))                                # (n, f·k)
        if Z is not None:
            q = Z.shape[0]
            X += self.Sr @ Z.reshape(q, f * k)
        # A X for the real A as a real product with the (re, im) columns of X side by side: a
        # complex X would make A complex (a copy of A per chunk) and the product complex
        X = np.ascontiguousarray(X)
        R = (A @ X.view(np.float64)).view(complex)
        R -= np.repeat(sc, k)[None, :] * X
        R.reshape(n, f, k)[...] += Bw[:, None, :]
        dY = self._left_times_pairs(R).reshape(r, f, k) * g
        dH = (self.CV @ dY.reshape(r, f * k)).reshape(p, f, k)
        dZ = None
        if Z is not None:
            SR = (self.Sinv_r @ R).reshape(q, f, k).transpose(1, 0, 2)           # (f, q, k)
            dZ = np.linalg.solve(Mq, SR).transpose(1, 0, 2)                       # (q, f, k)
            dH += (self.Cr @ dZ.reshape(q, f * k)).reshape(p, f, k)
        return dH, dY, dZ

    def _pair_bases(self):
        """Real bases of the eigenvector factors for the products of the refinement step, or
        ``None`` unless the eigenvalues come in adjacent conjugate pairs (LAPACK's order).

        The columns of ``V`` and the rows of ``Uᴴ`` (or of ``V⁻¹`` when it is formed) of a
        conjugate pair are conjugate, so a product with a complex matrix needs only the real
        and imaginary parts of the first member: ``v y₁ + v̄ y₂ = (Re v)(y₁ + y₂) + (Im v)
        i(y₁ − y₂)`` and ``w R = a + i b``, ``w̄ R = a − i b`` with ``a = (Re w) R``, ``b =
        (Im w) R`` — one real product (4 real operations per entry) instead of a complex one
        (8), half the flops of the two n × n products of every refined frequency and column.

        Returns ``(first, second, real, Qv, Ql, formed)``: the indices of the first and
        second members of the pairs and of the real eigenvalues, ``Qv`` (n, r) and ``Ql``
        (r, n) real, and whether ``Ql`` is of the formed ``V⁻¹`` (else of ``Uᴴ``)."""
        formed = hasattr(self, "_Wx")
        cached = getattr(self, "_pair_basis_cache", False)
        if cached is not False and (cached is None or cached[-1] == formed):
            return cached
        lam = self.lam
        first = np.flatnonzero(lam.imag > 0)
        second = first + 1
        real = np.flatnonzero(lam.imag == 0)
        if (2 * len(first) + len(real) != len(lam)
                or (len(first) and (second[-1] >= len(lam)
                                    or not np.array_equal(lam[second], lam[first].conj())))):
            self._pair_basis_cache = None
            return None
        nf = len(first)

        def columns(V, sign):
            # (n, r) real: Re of the first members, sign × Im of them, the real ones
            Q = np.empty((V.shape[0], V.shape[1]))
            Q[:, :nf] = V.real[:, first]
            Q[:, nf:2 * nf] = V.imag[:, first]
            if sign < 0:
                Q[:, nf:2 * nf] *= -1.0
            Q[:, 2 * nf:] = V.real[:, real]
            return Q

        Qv = columns(self.Vx, 1.0)
        # the rows of Uᴴ are the conjugated columns of U: Ql = (columns of U, Im negated)ᵀ,
        # kept as the transposed view of a C-ordered array (BLAS takes it as it is)
        Ql = columns(self._Wx.T, 1.0).T if formed else columns(self._VL, -1.0).T
        self._pair_basis_cache = (first, second, real, Qv, Ql, formed)
        return self._pair_basis_cache

    def _right_times(self, Y: np.ndarray) -> np.ndarray:
        """``V Y`` for a complex Y (r, N) of the diagonal part (:meth:`_pair_bases`; over
        the packed vectors of geev where the diagonal part is all of A)."""
        if getattr(self, "_diagonal_is_a", False):
            return self._vectors.right(Y)
        bases = self._pair_bases()
        if bases is None:
            return self.Vx @ Y
        first, second, real, Qv, _, _ = bases
        coef = np.empty(Y.shape, dtype=complex)
        nf = len(first)
        np.add(Y[first], Y[second], out=coef[:nf])
        coef[nf:2 * nf] = 1j * (Y[first] - Y[second])
        coef[2 * nf:] = Y[real]
        out = np.empty((Qv.shape[0], Y.shape[1]), dtype=complex)
        np.matmul(Qv, coef.view(np.float64), out=out.view(np.float64))
        return out

    def _left_times_pairs(self, R: np.ndarray) -> np.ndarray:
        """``V⁻¹ R`` for a complex R (n, N) as :meth:`_left_times` (no refinement), its n × n
        product over the real bases of :meth:`_pair_bases` (over the packed vectors of geev
        where the diagonal part is all of A and ``V⁻¹`` is not formed)."""
        if getattr(self, "_diagonal_is_a", False) and not hasattr(self, "_Wx"):
            return self._left_plain(np.asarray(R, dtype=complex))
        bases = self._pair_bases()
        if bases is None:
            return self._left_times(R)
        first, second, real, _, Ql, formed = bases
        Rc = np.ascontiguousarray(R, dtype=complex)
        P = np.empty((Ql.shape[0], Rc.shape[1]), dtype=complex)
        np.matmul(Ql, Rc.view(np.float64), out=P.view(np.float64))
        nf = len(first)
        UR = np.empty_like(P)
        a, b = P[:nf], 1j * P[nf:2 * nf]
        UR[first] = a + b
        UR[second] = a - b
        UR[real] = P[2 * nf:]
        if formed:
            return UR                                                  # V⁻¹ R itself
        out = UR / self._dots[:, None]
        for J, Ginv in self._clusters:
            out[J] = Ginv @ UR[J]
        return out

    def _mode_errors(self) -> np.ndarray:
        """First-order bound of the error of every computed eigenvalue of the diagonal part,
        ``|δλₖ| ≤ κₖ ‖rₖ‖`` (Golub & Van Loan, Matrix Computations, 4th ed., §7.2.2), with
        the residual ``rₖ = A vₖ − λₖ vₖ`` of a backward-stable eigensolver at its rounding
        level ``eps ‖|A| |vₖ|‖`` (one product of |A| with |V|, sparse when A is)."""
        if not hasattr(self, "_dlam"):
            A = abs(self._state_matrix())
            lam = self.lam
            # |v̄| = |v|: one product per conjugate pair when the pairs are adjacent (LAPACK's
            # order, the eigenvalue with Im λ > 0 first)
            neg = np.flatnonzero(lam.imag < 0)
            if getattr(self, "_diagonal_is_a", False):
                # from geev's packed vectors: no complex V needed
                keep, absv = self._vectors.abs_halves()
                rho = np.empty(len(lam))
                rho[keep] = np.linalg.norm(A @ absv, axis=0)
                rho[self._vectors.second] = rho[self._vectors.first]
            elif len(neg) and neg[0] > 0 and np.array_equal(lam[neg - 1], lam[neg].conj()):
                keep = np.flatnonzero(lam.imag >= 0)
                rho = np.empty(len(lam))
                rho[keep] = np.linalg.norm(A @ np.abs(self.Vx[:, keep]), axis=0)
                rho[neg] = rho[neg - 1]
            else:
                rho = np.linalg.norm(A @ np.abs(self.Vx), axis=0)
            self._dlam = np.finfo(float).eps * rho * self.kappa_modes
        return self._dlam

    def _scales(self, s: np.ndarray, h: np.ndarray, W: np.ndarray | None = None):
        """The output scales the probes and the a-priori bound are relative to, (p,): the
        largest |H| of each output over ``h`` (f, p, k).  An output that is zero to rounding —
        its largest |H| below ``ZERO_OUTPUT ‖cₒ‖ max ‖x‖``, with ``‖x(s)‖ ≤ Σₖ |wₖ B W| /
        |s − λₖ|`` (unit vₖ) over the frequencies ``s`` — is judged on the absolute size
        ``NOISE_FLOOR ‖cₒ‖ max ‖x‖`` instead: e.g. a lateral output of a symmetric train
        under vertical forces is exactly zero in a dense solve, 1e-28 of ‖cₒ‖‖x‖ after
        refinement and ~eps of it in a plain modal sum; relative to itself that rounding noise
        would be an error of order one at every probe."""
        WB = self.WB if W is None else self.WB @ W
        with np.errstate(divide="ignore"):
            g = 1.0 / np.abs(s[:, None] - self.lam[None, :])
        xmax = float(np.max(g @ np.abs(WB), initial=0.0))
        if self.q:
            xmax = max(xmax, float(np.abs(self.Br).max(initial=0.0)) * float(np.max(
                1.0 / np.abs(s[:, None] - np.linalg.eigvals(self.T11)[None, :]),
                initial=0.0)))
        size = np.linalg.norm(self.C, axis=1) * xmax
        # over frequency first (the outer axis of a (frequency, output, input) array, the
        # inner one of the modal layout): a reduction over axes (0, 2) at once runs an inner
        # loop over the few inputs, 8× slower on the coach's probe combinations (measured)
        scale = np.abs(h).max(axis=0).max(axis=1)
        zero = scale <= ZERO_OUTPUT * size
        scale[zero] = np.maximum(scale[zero], NOISE_FLOOR * size[zero])
        scale[~(scale > 0)] = 1.0
        return scale

    def _yardsticks(self, s: np.ndarray, h: np.ndarray, hp: np.ndarray) -> np.ndarray:
        """(p, m): what the error of each channel at the probes is measured against.

        ``Mₒᵢ`` is the largest |H| of channel (o, i) over the plain sum ``h`` (F, p, m) and the
        refined probes ``hp``, ``Sₒ`` the output's scale (:meth:`_scales`: its largest |H|,
        or the noise floor of an output zero to rounding) and ``cᵢ = maxₒ Mₒᵢ`` the size of
        input column i.  The yardstick is ``min(Sₒ, cᵢ maxⱼ Mₒⱼ/cⱼ)``: never above the
        output's largest |H| (the accuracy goal is relative to it, so an accepted probe is
        within ``REFINE_TOL`` of it in every channel), and for an input of a smaller unit
        (a small ``cᵢ``) as much smaller, so that an error confined to its channels is seen
        as well.  Outputs judged on the noise floor keep it."""
        M = np.maximum(np.abs(h).max(axis=0), np.abs(hp).max(axis=0))          # (p, m)
        scale = self._scales(s, M[None])                                         # (p,)
        col = M.max(axis=0)
        col[~(col > 0)] = 1.0
        yard = np.minimum(scale[:, None], col[None, :] * (M / col[None, :]).max(
            axis=1, keepdims=True))
        floor = ~(M.max(axis=1) >= scale)
        yard[floor] = scale[floor, None]
        return np.where(yard > 0, yard, scale[:, None])

    def rounding_bound(self, s: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """A-priori bound of the rounding error of the plain modal sum at ``s`` (f,), the
        largest over outputs relative to ``scale`` (p,): the eigenvalue errors
        ``|δλₖ|`` (:meth:`_mode_errors`) change the term ``Kₖ/(s − λₖ)`` by ``Kₖ δλₖ/(s −
        λₖ)²`` to first order, so ``|ΔHₒ(s)| ≲ Σₖ |δλₖ| |cₒ vₖ| maxᵢ |wₖ bᵢ| / |s − λₖ|²``.
        It grows like 1/|s − λ|² next to a lightly damped pole — the place where the modal sum
        loses digits (the residue errors and the cancellation among terms, O(eps) per term
        away from the poles, were below it by three orders and more on every benchmark family)."""
        if not len(s):
            return np.zeros(0)
        K = np.abs(self.CV).T * np.abs(self.WB).max(axis=1)[:, None]      # (r, p)
        with np.errstate(divide="ignore"):
            g = 1.0 / np.abs(s[:, None] - self.lam[None, :]) ** 2
        b = (g @ (self._mode_errors()[:, None] * K)) / scale[None, :]
        return b.max(axis=1, initial=0.0)

    def _peak_probes(self, s: np.ndarray, scale: np.ndarray, taken: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Grid indices (and their poles) of the peak probes: the grid point nearest to the
        poles in the span of the grid whose modal terms peak highest relative to an
        output's scale ``Sₒ`` (``scale``, :meth:`_scales`), ``Pₖ = maxₒ |cₒvₖ| maxᵢ |wₖbᵢ| /
        (|Re λₖ| Sₒ)`` (the term's size at
        resonance), in decreasing order, as many as cost at most ``PEAK_PROBE_SHARE`` of the
        plain sum's GEMM; points probed already are skipped.

        The a-priori bound (:meth:`rounding_bound`) models the eigenvalue errors only; an
        error of a residue shows as ``δKₖ/(s − λₖ)``, largest next to the poles of the
        largest terms whatever their damping (measured on the freight wagon on the
        servo-hydraulic stand: 5.7e-10 of an output's largest |H| next to its 6.4 and 6.7 Hz
        modes, ζ = 0.07, where the bound said 3e-12)."""
        F = len(s)
        n, m = self.A.shape[0], self.B.shape[1]
        p, r = self.C.shape[0], len(self.lam)
        budget = int(PEAK_PROBE_SHARE * 4.0 * F * r * p * m / max(8.0 * n * n * m, 1.0))
        lam = self.lam
        idx = np.flatnonzero((lam.imag >= 0) & (lam.real < 0) & _in_span(lam, s))
        if budget <= 0 or not len(idx) or F == 0:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=complex)
        K = np.abs(self.CV[:, idx]).T * np.abs(self.WB[idx]).max(axis=1)[:, None]  # (k, p)
        peak = (K / scale[None, :]).max(axis=1) / np.abs(lam[idx].real)
        order = idx[np.argsort(-peak, kind="stable")]
        at = _nearest(s, lam[order])
        fresh = ~np.isin(at, taken)
        at, poles = at[fresh], lam[order][fresh]
        _, first = np.unique(at, return_index=True)      # one probe per grid point
        keep = np.sort(first)[:budget]
        return at[keep], poles[keep]

    def evaluate_auto(self, s: np.ndarray) -> tuple[np.ndarray, bool]:
        """The plain modal sum, checked by residual refinement at probe frequencies and
        refined where a probe changes by more than ``REFINE_TOL`` of an output's largest |H|.

        Candidate probes: 16 spread over the grid, plus the grid point nearest to every
        lightly damped pole in the band.  The modal sum is least accurate next to a lightly
        damped pole (its rounding grows like 1/|s − λ|²: 6e-10 at 1 mHz from the coach's
        undamped 1.05 Hz longitudinal mode, ζ = 5e-5).  A candidate is probed only where the
        a-priori bound (:meth:`rounding_bound`) times ``BOUND_SAFETY`` exceeds the tolerance;
        ``SAFETY_PROBES`` of the spread points are always probed (they check what the bound
        does not model), and the peak probes (:meth:`_peak_probes`: next to the poles of the
        largest terms, for the residue errors the bound does not model).  A failing pole or
        peak probe refines the grid points within the radius where
        the 1/|s − λ| growth stays above the tolerance (1.5 times it, for safety), a failing
        spread probe the whole grid.

        The probes refine every input column, and each channel's change is measured against
        its yardstick (:meth:`_yardsticks`: at most the output's largest |H|, smaller for an
        input of a smaller unit), so a probe that passes bounds the plain sum's error there in
        every channel by ``REFINE_TOL`` of the output's largest |H| (plus the refined value's
        own error, ~1e-12 of it on the stands)."""
        h = self.evaluate(s)
        F = len(s)
        self.direct = np.zeros(0, dtype=int)
        spread = np.unique(np.linspace(0, F - 1, min(F, 16)).astype(int))
        # lightly damped poles (ζ < 0.05: elsewhere |s − λ| ≥ |Re λ| bounds the growth by 20)
        # within the span of the grid
        lam = self.lam[self.lam.imag >= 0]
        if self.q:
            lam = np.concatenate([lam, np.linalg.eigvals(self.T11)])
        lam = lam[(-lam.real < 0.05 * np.abs(lam)) & _in_span(lam, s)]
        near = _nearest(s, lam)
        candidates = np.unique(np.concatenate([spread, near]))
        scale = self._scales(s[candidates], h)
        bound = dict(zip(candidates.tolist(), (BOUND_SAFETY * self.rounding_bound(
            s[candidates], scale)).tolist(), strict=True))
        always = spread[np.unique(np.linspace(0, len(spread) - 1, min(len(spread),
                                                                      SAFETY_PROBES)).astype(int))]
        probe = np.unique(np.concatenate(
            [always, [k for k in candidates.tolist() if bound[k] > REFINE_TOL]])).astype(int)
        # the scales of the bound (over the candidates: an F × r pass over the whole grid
        # for the zero-output test cost 10–20 ms at 1 000 states, measured)
        peaks, peak_lam = self._peak_probes(s, scale, probe)
        probe = np.unique(np.concatenate([probe, peaks])).astype(int)
        self.probes = probe        # the probed grid indices of the last call (for inspection)
        # every input column refined at the probes: a random combination of the columns
        # (formerly two for more than two inputs, at a quarter of the cost for the coach's 8)
        # does not bound the error of each channel — the errors of the columns may cancel in
        # it, and relative to the combination's own largest |H| (the channels of an output
        # added up) it understated the error of the power car on the servo-hydraulic stand at
        # 0.1 Hz by 2.8× (1.2e-10 seen, 3.4e-10 of the output's largest |H| in fact)
        hp = self.evaluate_refined(s[probe])
        if not np.all(np.isfinite(hp)):
            return self.evaluate_refined(s, scale=scale), True
        err = np.max(np.abs(hp - h[probe]) / self._yardsticks(s[probe], h, hp)[None],
                     axis=(1, 2))                                      # per probe
        self.probe_errors = err
        failing = probe[err > REFINE_TOL]
        if not len(failing):
            return h, False
        if not np.all(np.isin(failing, np.concatenate([near, peaks]))):
            return self.evaluate_refined(s, scale=scale), True
        # only pole probes fail: refine around each of their poles
        err_at = dict(zip(probe.tolist(), err.tolist(), strict=True))
        local = np.zeros(F, dtype=bool)
        for k, lk in zip([*near.tolist(), *peaks.tolist()], [*lam, *peak_lam], strict=True):
            if err_at.get(k, 0.0) > REFINE_TOL:
                radius = 1.5 * abs(s[k] - lk) * err_at[k] / REFINE_TOL
                local |= np.abs(s - lk) <= radius
        idx = np.flatnonzero(local)
        h[idx] = self.evaluate_refined(s[idx], scale=scale)
        return h, True


def _in_span(lam: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Whether each pole's modulus lies within the span of the grid ``s``, widened by a
    factor 2 on either side (``0.5 min |s| ≤ |λ| ≤ 2 max |s|``): the poles next to which
    the grid points are probed."""
    mag, ss = np.abs(lam), np.abs(s)
    return (mag >= 0.5 * ss.min(initial=np.inf)) & (mag <= 2.0 * ss.max(initial=0.0))


def _nearest(s: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """For every ``λ`` the index of the grid point of ``s`` nearest to it.  On a grid of the
    imaginary axis in increasing order (a frequency response) ``|jω − λ|² = (Re λ)² + (ω −
    Im λ)²``, so it is the grid point nearest to ``Im λ``: a binary search, O(log F) per λ
    instead of F distances; any other grid, all distances."""
    if not len(lam):
        return np.zeros(0, dtype=int)
    w = s.imag
    if len(s) > 1 and np.all(s.real == 0) and np.all(np.diff(w) > 0):
        b = lam.imag
        hi = np.clip(np.searchsorted(w, b), 1, len(w) - 1)
        lo = hi - 1
        # the first of two equally near points, as argmin would take
        return np.where(np.abs(w[hi] - b) < np.abs(w[lo] - b), hi, lo)
    return np.argmin(np.abs(s[None, :] - lam[:, None]), axis=1)


def _h_modal(sys_: StateSpace, s: np.ndarray, form: ModalForm | None = None) -> np.ndarray:
    """(F, p, m) by modal superposition (with the split-off ill-conditioned block)."""
    form = form or ModalForm(sys_)
    if not form.ok:
        raise AnalysisError(f"system '{sys_.name}': the eigenvector matrix is too ill-"
                            "conditioned for modal superposition; use method='schur'")
    return form.evaluate_auto(s)[0]


# ----------------------------------------------------------------------------- route choice
#: Cost constants of the route model, in real floating-point operations at the speed of a
#: matrix product (GEMM) on this machine (measured with OMP_NUM_THREADS=1 on the 360- and
#: 1 080-state random-coupled models and the 1 000-state chain of benchmarks/models.py: the
#: Schur route 230–500 n² per frequency and solved column; a banded LU step ~40 per band
#: entry including the Python loop).  geev with both eigenvector sets: 0.78 s at 1 080 states
#: on the idle machine against a best-of-5 GEMM rate of 42 GFlop/s, i.e. 26 n³ (the earlier
#: 140 n³ was timed on a loaded machine against the unloaded GEMM rate, and made the modal
#: route look 5× dearer than it is).  The per-frequency routes are timed when they come close
#: (:func:`route_costs`), so these constants only need to separate routes whose costs differ
#: by orders of magnitude.
EIG_FLOPS = 30.0
SCHUR_FLOPS = 200.0
SCHUR_STEP_FLOPS = 400.0
BAND_STEP_FLOPS = 40.0
SPARSE_STEP_FLOPS = 40.0
#: Fixed cost of solving one more independent part (its route choice, balancing, checks and
#: probes), s: the coach on its stand (84 states, two parts of 42) took 30 ms by parts against
#: 20 ms whole at 2 000 frequencies (best of 7, one thread), so below ~10 ms of saved
#: eigendecomposition a split does not pay
PART_OVERHEAD_S = 0.01
#: Largest ratio of the sum over the parts of an output's largest |H| to the largest |H| of
#: their sum: each part's response is accurate to ``REFINE_TOL`` of its own size, so the sum is
#: within 1e-9 of its own size (the accuracy goal, 3.3 × REFINE_TOL) while the ratio stays
#: below 3; above it (the parts cancel) the whole system is solved instead
PART_CANCELLATION = 3.0
#: Fixed Python cost per frequency of the per-frequency routes (banded, sparse), s.
STEP_OVERHEAD_S = 5.0e-6
SPLU_OVERHEAD_S = 1.0e-4


@functools.lru_cache(maxsize=1)
def gemm_rate() -> float:
    """Real floating-point operations per second of a 256 × 256 matrix product on this
    machine (best of 5; measured once per process): the unit of the route cost model."""
    import time

    X = np.random.default_rng(0).standard_normal((256, 256))
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        X @ X
        best = min(best, time.perf_counter() - t0)
    return 2.0 * 256 ** 3 / max(best, 1e-9)


@dataclass(frozen=True)
class Structure:
    """The sparsity of a state matrix after reverse Cuthill–McKee reordering (O(nnz)).

    ``lower``/``upper`` are the half-bandwidths of the reordered matrix, ``envelope`` the sum
    over rows of the squared row envelope width ``Σ_i (i − first column of row i + 1)²``: an
    upper bound of the operations of an LU without pivoting inside the envelope (the fill of
    such an LU stays in the envelope; George & Liu, Computer Solution of Large Sparse Positive
    Definite Systems, Prentice-Hall 1981, envelope methods), used to decide whether a sparse
    LU can pay off."""

    n: int
    nnz: int
    perm: np.ndarray
    lower: int
    upper: int
    envelope: float


def structure(A) -> Structure:
    """The :class:`Structure` of a dense or scipy.sparse square matrix."""
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    A = sparse_copy(A, density=1.0)
    n = A.shape[0]
    pattern = (abs(A) + abs(A).T).tocsr()
    perm = reverse_cuthill_mckee(pattern, symmetric_mode=True)
    P = pattern[perm][:, perm].tocoo()
    lower = int(np.max(P.row - P.col, initial=0))
    upper = int(np.max(P.col - P.row, initial=0))
    first = np.full(n, n, dtype=np.int64)
    np.minimum.at(first, P.row, P.col)
    width = np.maximum(np.arange(n) - np.minimum(first, np.arange(n)) + 1, 1)
    return Structure(n, int(A.nnz), perm, lower, upper, float(np.sum(width.astype(float) ** 2)))


@dataclass(frozen=True)
class RouteChoice:
    """The route the automatic choice takes, why, and the estimated cost of every route (s,
    ``inf`` where a route does not apply)."""

    method: str
    reason: str
    estimates: dict[str, float]

    def describe(self) -> str:
        """``"modal 0.41 s, schur 1.9 s, …"`` (estimates, cheapest first)."""
        items = sorted(self.estimates.items(), key=lambda kv: kv[1])
        return ", ".join(f"{k} {v:.3g} s" if np.isfinite(v) else f"{k} n/a" for k, v in items)


def route_costs(sys_: StateSpace, n_frequencies: int, *,
                trial: bool = True, s: np.ndarray | None = None,
                sparse_a=None) -> RouteChoice:
    """Estimate the cost of each route for ``n_frequencies`` frequencies and pick the cheapest.

    Model (operations at GEMM speed, divided by :func:`gemm_rate`; n states, p outputs, m
    inputs, F frequencies, r ≤ n modes)::

        modal   EIG_FLOPS n³ + 8 p m n F (one real GEMM over conjugate pairs)
                + 16 n² min(m, 2) min(F, 20 + n/8)   (residual refinement at the probes:
                two complex n × n products per probe and column)
        schur   SCHUR_FLOPS n³ + SCHUR_STEP_FLOPS n² min(p, m) F
        banded  F (BAND_STEP_FLOPS n (2 k_l + k_u + 1)(k_l + 1 + min(p, m))) + overhead,
                only when the half-bandwidth after RCM is ≤ BAND_MAX
        sparse  F (SPARSE_STEP_FLOPS · envelope) + overhead

    When the estimate of a per-frequency route (banded, sparse) is within 3× of the best
    dense route, the route itself is timed at ``TRIAL_FREQUENCIES`` frequencies of the grid
    ``s`` (lowest, middle, highest; a typical ``s`` when no grid is given) — factorisation,
    solve for the right-hand sides and the output product, as it runs — and its one-off set-up
    + F × the cost per frequency replaces the estimate (the operation counts ignore pivoting,
    cache and loop costs: on a 1 020-state train they were 2–10× below the measured times).
    Before the reordering, lower bounds of the banded and sparse estimates valid for every
    ordering (:func:`pattern_bounds`, O(n²) from the pattern) are compared with
    3× the best dense route: when both exceed it, neither route could be timed nor chosen,
    the reordering is skipped, the bounds stand in the estimates and the reason says so.

    Accuracy conditions are checked when a route runs: the modal route falls back to the
    Schur route when its eigenvectors cannot be split into a well-conditioned diagonal part
    (the fallback costs one more O(n³) decomposition, never a dense solve per frequency).

    ``sparse_a`` is a CSR copy of ``sys_.A`` when the caller has one
    (:func:`railrig.equations.sparsity.sparse_copy`), for the reordering and the trials."""
    n = sys_.n_states
    p, m = sys_.C.shape[0], sys_.B.shape[1]
    F = max(int(n_frequencies), 1)
    rate = gemm_rate()
    k = min(p, m)
    est = {"modal": (EIG_FLOPS * n ** 3 + 8.0 * p * m * n * F
                     + 16.0 * n * n * min(m, 2) * min(F, 20 + n // 8)) / rate + 1e-3,
           "schur": (SCHUR_FLOPS * n ** 3 + SCHUR_STEP_FLOPS * n * n * k * F) / rate + 1e-3,
           "banded": np.inf, "sparse": np.inf}
    notes = []
    from .largescale import dense_bytes, memory_limit

    limit = memory_limit()
    if dense_bytes(n) > limit:
        # the modal and Schur routes hold dense n × n factors: not an option beyond the limit
        est["modal"] = est["schur"] = np.inf
        notes.append(f"dense routes need {dense_bytes(n) / 2**30:.1f} GiB, more than the "
                     f"memory limit {limit / 2**30:.1f} GiB")
    best_dense = min(est["modal"], est["schur"])
    lower = _per_frequency_lower_bounds(sys_.A, F, k, rate) if n >= 16 else None
    if lower is not None and min(lower.values()) >= 3.0 * best_dense:
        # neither per-frequency route could be timed (that needs an estimate within 3× of the
        # dense routes) nor win: the reordering that would refine their estimates is skipped
        est.update(lower)
        notes.append("banded and sparse LU ruled out by lower bounds of their cost for any "
                     "ordering (half-bandwidth ≥ half the largest row degree, envelope ≥ "
                     "(n + edges)²/n), no reordering computed")
        if not np.isfinite(lower["banded"]):
            notes.append(f"half-bandwidth > {BAND_MAX}")
    elif n >= 16:
        S = sparse_copy(sys_.A, density=1.0) if sparse_a is None else sparse_a
        st = structure(S)
        kl, ku = st.lower, st.upper
        if max(kl, ku) <= BAND_MAX:
            est["banded"] = F * (BAND_STEP_FLOPS * n * (2 * kl + ku + 1) * (kl + 1 + k) / rate
                                 + STEP_OVERHEAD_S)
        else:
            notes.append(f"half-bandwidth after RCM {max(kl, ku)} > {BAND_MAX}")
        est["sparse"] = F * (SPARSE_STEP_FLOPS * 8.0 * st.envelope / rate + SPLU_OVERHEAD_S)
        if trial and F > TRIAL_FREQUENCIES:
            s_trial = _trial_frequencies(sys_, s)
            timed = []
            for key, run in (("banded", lambda: _banded_step(sys_, st, S)),
                             ("sparse", lambda: _superlu_step(sys_, S))):
                if np.isfinite(est[key]) and est[key] < 3.0 * best_dense:
                    est[key] = time_per_frequency(run, s_trial, F, 3.0 * best_dense)
                    timed.append(key)
            if timed:
                notes.append(f"{' and '.join(timed)} timed at {len(s_trial)} frequencies")
    else:
        notes.append("fewer than 16 states: dense routes")
    if not any(np.isfinite(v) for v in est.values()):
        from .largescale import check_dense_fits

        check_dense_fits(n, "the frequency response (modal or Schur route)")
    method = min(est, key=est.get)
    why = f"cheapest estimated route ({RouteChoice(method, '', est).describe()})"
    if notes:
        why += "; " + "; ".join(notes)
    return RouteChoice(method, why, est)


def pattern_bounds(A) -> tuple[int, float]:
    """Lower bounds, valid for every ordering of the states, of the half-bandwidth and of the
    envelope ``Σᵢ wᵢ²`` (:class:`Structure`) of the symmetric pattern of ``A`` (dense or
    scipy.sparse), from the pattern alone: O(n²) on a dense A, no reordering.

    A row with ``d`` off-diagonal neighbours in the symmetric pattern has them in ``d``
    distinct columns other than its own, so one of them is at least ``⌈d/2⌉`` away: the
    half-bandwidth of any ordering is at least ``⌈d_max/2⌉``.  The envelope width ``wᵢ`` of
    row i is at least one plus the number of its neighbours ordered before it, and each of the
    ``E`` edges is counted so in exactly one of its two rows, so ``Σ wᵢ ≥ n + E`` and, by the
    Cauchy–Schwarz inequality, ``Σ wᵢ² ≥ (n + E)²/n``.

    Returns ``(half_bandwidth, envelope)``."""
    import scipy.sparse as sp

    if sp.issparse(A):
        P = (abs(A) + abs(A).T).tocsr()
        P.setdiag(0)
        P.eliminate_zeros()
        degree = np.diff(P.indptr)
    else:
        nz = np.asarray(A) != 0
        P = nz | nz.T
        np.fill_diagonal(P, False)
        degree = np.count_nonzero(P, axis=1)
    n = len(degree)
    if n == 0:
        return 0, 0.0
    edges = float(degree.sum()) / 2.0
    return int(-(-int(degree.max()) // 2)), (n + edges) ** 2 / n


def _per_frequency_lower_bounds(A, n_frequencies: int, k: int,
                                rate: float) -> dict[str, float]:
    """Lower bounds of the banded and sparse estimates of :func:`route_costs` for every
    ordering (:func:`pattern_bounds`: both estimates grow with the half-bandwidth and the
    envelope, ``lower = upper`` for the symmetric pattern); ``inf`` for the banded route when
    the half-bandwidth exceeds ``BAND_MAX`` in any ordering."""
    half, envelope = pattern_bounds(A)
    n, F = A.shape[0], n_frequencies
    banded = (F * (BAND_STEP_FLOPS * n * (3 * half + 1) * (half + 1 + k) / rate
                   + STEP_OVERHEAD_S) if half <= BAND_MAX else np.inf)
    return {"banded": banded,
            "sparse": F * (SPARSE_STEP_FLOPS * 8.0 * envelope / rate + SPLU_OVERHEAD_S)}


#: Frequencies at which a per-frequency route is timed by the automatic choice
TRIAL_FREQUENCIES = 3
#: Timings of a trial (the shortest counts)
TRIAL_REPEATS = 3


def _trial_frequencies(sys_: StateSpace, s: np.ndarray | None) -> np.ndarray:
    """The lowest, middle and highest of the grid ``s`` (by modulus), or a typical ``s``
    (``j √max|A|``) repeated when there is no grid."""
    if s is not None and len(s):
        order = np.argsort(np.abs(s), kind="stable")
        pick = order[np.unique(np.linspace(0, len(s) - 1, TRIAL_FREQUENCIES).astype(int))]
        return np.asarray(s, dtype=complex)[pick]
    s0 = 1j * max(float(np.abs(sys_.A).max(initial=0.0)), 1.0) ** 0.5
    return np.full(TRIAL_FREQUENCIES, s0)


def time_per_frequency(setup, s: np.ndarray, n_frequencies: int,
                        give_up: float = np.inf) -> float:
    """Estimated seconds of a per-frequency route over ``n_frequencies`` frequencies:
    ``setup()`` (timed once) returns the step ``s ↦ H(s)``, which is timed at each trial
    frequency ``s`` ``TRIAL_REPEATS`` times after one untimed call (the first call loads the
    LAPACK/SuperLU wrappers); the shortest time of each frequency counts (on a shared machine
    a run is only ever slowed down by the others) and their mean is the cost per frequency.
    ``inf`` if the route does not apply or fails.  When the first call alone, times
    ``n_frequencies``, already exceeds ``give_up`` (s) the route cannot win and that product
    is returned without further timing."""
    import time

    try:
        t0 = time.perf_counter()
        step = setup()
        fixed = time.perf_counter() - t0
        if step is None:
            return np.inf
        t0 = time.perf_counter()
        step(s[0])
        first = time.perf_counter() - t0
        if fixed + n_frequencies * first > give_up:
            return fixed + n_frequencies * first
        per = []
        for sk in s:
            best = np.inf
            for _ in range(TRIAL_REPEATS):
                t0 = time.perf_counter()
                step(sk)
                best = min(best, time.perf_counter() - t0)
            per.append(best)
    except (AnalysisError, RuntimeError, np.linalg.LinAlgError):
        return np.inf
    return fixed + n_frequencies * float(np.mean(per))


BAND_MAX = 64  #: banded LAPACK route when the reordered A has at most this half-bandwidth


def _h_banded(sys_: StateSpace, s: np.ndarray, st: Structure | None = None,
              sparse_a=None) -> np.ndarray | None:
    """(F, p, m) by a banded LU (LAPACK gbsv) of ``sI − A`` per frequency after one reverse
    Cuthill–McKee reordering of A; ``None`` when the reordered bandwidth exceeds ``BAND_MAX``.

    Mechanical chains and stands give state matrices of small bandwidth once the position and
    velocity of each DOF are numbered together; the cost per frequency is then O(n·b²)."""
    step = _banded_step(sys_, st, sparse_a)
    if step is None:
        return None
    out = np.empty((len(s), len(sys_.outputs), len(sys_.inputs)), dtype=complex)
    for k, sk in enumerate(s):
        out[k] = step(sk)
    return out


def _banded_step(sys_: StateSpace, st: Structure | None = None, sparse_a=None):
    """The per-frequency step of :func:`_h_banded`, ``s ↦ H(s)`` (p, m), after the one-off
    reordering and band storage; ``None`` when the half-bandwidth exceeds ``BAND_MAX``.
    ``sparse_a``: a CSR copy of ``sys_.A`` when the caller has one."""
    A = sparse_copy(sys_.A, density=1.0) if sparse_a is None else sparse_a
    st = structure(A) if st is None else st
    if max(st.lower, st.upper) > BAND_MAX:
        return None
    perm = st.perm
    Ap = A[perm][:, perm].tocoo()
    lower = int(np.max(Ap.row - Ap.col, initial=0))
    upper = int(np.max(Ap.col - Ap.row, initial=0))
    n = A.shape[0]
    p, m = sys_.C.shape[0], sys_.B.shape[1]
    transposed = p < m  # solve (sI − A)ᵀ y = Cᵀ when there are fewer outputs than inputs
    if transposed:
        lower, upper = upper, lower
        rows, cols = Ap.col, Ap.row
        rhs = sys_.C[:, perm].T.astype(complex)
    else:
        rows, cols = Ap.row, Ap.col
        rhs = sys_.B[perm].astype(complex)
    # LAPACK gbsv storage: kl spare rows on top for the fill-in of partial pivoting, then the
    # band of −A with a[i, j] at row kl + ku + i − j
    ab0 = np.zeros((2 * lower + upper + 1, n), dtype=complex)
    ab0[lower + upper + rows - cols, cols] = -Ap.data
    (gbsv,) = sla.get_lapack_funcs(("gbsv",), (ab0, rhs))
    Cp, Bp = sys_.C[:, perm], sys_.B[perm]
    ab = np.empty_like(ab0)

    def step(sk):
        ab[...] = ab0
        ab[lower + upper] += sk
        _, _, x, info = gbsv(lower, upper, ab, rhs, overwrite_ab=True, overwrite_b=False)
        if info != 0:
            raise AnalysisError(f"system '{sys_.name}': sI − A is singular at s = {sk}")
        return (x.T @ Bp) if transposed else (Cp @ x)

    return step


def _h_superlu(sys_: StateSpace, s: np.ndarray, sparse_a=None) -> np.ndarray:
    """(F, p, m): one sparse LU (SuperLU, partial pivoting) of ``sI − A`` per frequency,
    solved for the fewer of B's columns or C's rows (transposed solve)."""
    step = _superlu_step(sys_, sparse_a)
    out = np.empty((len(s), len(sys_.outputs), len(sys_.inputs)), dtype=complex)
    for k, sk in enumerate(s):
        out[k] = step(sk)
    return out


def _superlu_step(sys_: StateSpace, sparse_a=None):
    """The per-frequency step of :func:`_h_superlu`, ``s ↦ H(s)`` (p, m); ``sparse_a``: a CSR
    copy of ``sys_.A`` when the caller has one."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    A = (sparse_copy(sys_.A, density=1.0) if sparse_a is None else sparse_a).tocsc()
    n = A.shape[0]
    eye = sp.identity(n, format="csc", dtype=complex)
    p, m = sys_.C.shape[0], sys_.B.shape[1]
    Bc = sys_.B.astype(complex)
    Ct = sys_.C.T.astype(complex)

    def step(sk):
        lu = spl.splu((sk * eye - A).tocsc(), permc_spec="MMD_AT_PLUS_A")
        if m <= p:
            return sys_.C @ lu.solve(Bc)
        return lu.solve(Ct, trans="T").T @ sys_.B

    return step


def _h_schur(sys_: StateSpace, s: np.ndarray) -> np.ndarray:
    """(F, p, m) through the complex Schur form and one LAPACK trsyl per input column."""
    A, B, C = sys_.A, sys_.B, sys_.C
    p, m = C.shape[0], B.shape[1]
    dual = p < m
    if dual:  # H^T = B^T (sI - A^T)^-1 C^T
        A, B, C = A.T, C.T, B.T
    T, Z = sla.schur(A.astype(complex), output="complex")
    Zh = Z.conj().T
    trsyl = sla.get_lapack_funcs("trsyl", (T,))
    F = len(s)
    res = np.empty((F, C.shape[0], B.shape[1]), dtype=complex)
    Tf = np.asfortranarray(T)

    def solve(S, rhs):
        # T Y − Y S = scale · (−Zᴴ rhs), S diagonal: column l is (s_l I − T)⁻¹ Zᴴ rhs_l
        Y, scale, info = trsyl(Tf, S, np.asfortranarray(-(Zh @ rhs)), isgn=-1)
        if info < 0:
            raise AnalysisError(f"LAPACK trsyl failed (info={info})")
        return Z @ (Y / scale)

    for a in range(0, F, _SCHUR_CHUNK):
        sc = s[a:a + _SCHUR_CHUNK].astype(complex)
        S = np.asfortranarray(np.diag(sc))
        for j in range(B.shape[1]):
            b = np.repeat(B[:, j:j + 1].astype(complex), len(sc), axis=1)     # (n, f)
            X = solve(S, b)
            # one step of residual refinement with A itself (Golub & Van Loan §3.5.3)
            X = X + solve(S, b - X * sc[None, :] + A @ X)
            res[a:a + len(sc), :, j] = (C @ X).T
    if dual:
        res = np.transpose(res, (0, 2, 1))
    return res


def _h_direct(sys_: StateSpace, s: np.ndarray) -> np.ndarray:
    n = sys_.n_states
    eye = np.eye(n)
    out = np.empty((len(s), len(sys_.outputs), len(sys_.inputs)), dtype=complex)
    for k, sk in enumerate(s):
        out[k] = sys_.C @ np.linalg.solve(sk * eye - sys_.A, sys_.B)
    return out


#: Whether the modal frequency-response route derives the left eigenvectors from the right
#: ones when A is the companion form of symmetric M, C, K (railrig.equations.companion).  On:
#: on the idle machine (load 0.3–1.4, one BLAS thread, benchmarks/bound.py, per-round medians)
#: the whole frequency response took 0.83 (random 1 080-state model) and 0.93 (5-coach train) of
#: the time with geev's own left vectors.  On a loaded machine the gain was within the noise
#: (0.95–1.08): the derived vectors are less biorthogonal, and the refinement steps that restore
#: V⁻¹ V = I cost part of what geev saves.  modal_analysis, which needs no V⁻¹, derives them too.
DERIVE_LEFT_VECTORS = True


def modal_form(sys_: StateSpace, derive_left: bool | None = None, sparse_a=None,
               companion: CompanionForm | None = None) -> tuple[ModalForm, StateSpace]:
    """The :class:`ModalForm` of the balanced ``sys_`` (gebal's scale, see
    :mod:`railrig.analysis.numerics`), and that balanced system.  With ``derive_left``
    (default ``DERIVE_LEFT_VECTORS``) and ``sys_.A`` the plain companion form of the model's
    symmetric M, C, K (:func:`railrig.equations.companion.companion_form`), geev computes the
    right eigenvectors only and the left ones are derived from them; otherwise geev computes
    both sets.  ``sparse_a``: a CSR copy of ``sys_.A`` when the caller has one
    (:func:`railrig.equations.sparsity.sparse_copy`; made here otherwise), for the checks of
    the companion form and the products with A.  ``companion``: the companion form of
    ``sys_.A`` when the caller knows it (an independent part of a larger system, which carries
    no mechanics of its own: :meth:`CompanionForm.part`); it is then not checked again."""
    if not np.all(np.isfinite(sys_.A)):
        raise AnalysisError(f"system '{sys_.name}': A has non-finite entries")
    scale = _balancing_scale(sys_.A)
    bal = _balanced(sys_, scale)
    S = sparse_copy(sys_.A) if sparse_a is None else sparse_a
    derive = DERIVE_LEFT_VECTORS if derive_left is None else derive_left
    if not derive:
        companion = None
    elif companion is None:
        companion = companion_form(sys_, S)
    if companion is not None:
        companion = companion.with_scale(scale)
    Sb = None
    if S is not None:
        # S⁻¹ A S over the non-zeros, the same products as the dense balancing (exact:
        # powers of two)
        rows = np.repeat(np.arange(S.shape[0]), np.diff(S.indptr))
        Sb = S.copy()
        Sb.data = S.data * (1.0 / scale)[rows] * scale[S.indices]
    return ModalForm(bal, companion=companion, sparse_a=Sb), bal


def _modal_or_schur(sys_: StateSpace, s: np.ndarray, info: dict,
                    sparse_a=None, companion: CompanionForm | None = None
                    ) -> tuple[np.ndarray, str]:
    form, bal = modal_form(sys_, sparse_a=sparse_a, companion=companion)
    if form.ok:
        h, refined = form.evaluate_auto(s)
        if refined:
            info["route_reason"] += "; residual refinement where probes differed by more " \
                f"than {REFINE_TOL:g}"
            direct = len(form.direct)
            if direct:
                info["route_reason"] += (f", dense LU solves at {direct} frequencies where the "
                                         "refinement stalled")
        return h, "modal+refined" if refined else "modal"
    info["route_reason"] += (f"; the modal split failed ({form.q} eigenvalues with condition "
                             f"> {EIGEN_CONDITION_LIMIT:g}), so the Schur route ran")
    return _h_schur(bal, s), "schur"


def _auto_route(sys_: StateSpace, s: np.ndarray, info: dict, S,
                companion: CompanionForm | None = None) -> tuple[np.ndarray, str]:
    """H (F, p, m) of the whole ``sys_`` by the route :func:`route_costs` picks; the reason
    and the estimates go into ``info``.  ``S``: the CSR copy of ``sys_.A`` (or ``None``);
    ``companion``: its companion form when known (see :func:`modal_form`)."""
    choice = route_costs(sys_, len(s), s=s, sparse_a=S)
    info["route_reason"] = choice.reason
    info["route_estimates"] = choice.describe()
    if choice.method == "modal":
        return _modal_or_schur(sys_, s, info, S, companion)
    if choice.method == "schur":
        return _h_schur(_balanced(sys_), s), "schur"
    if choice.method == "banded":
        return _h_banded(sys_, s, sparse_a=S), "banded"
    return _h_superlu(sys_, s, S), "sparse"


def parts_pay(parts: Parts) -> bool:
    """Whether solving by the independent ``parts``
    (:func:`railrig.equations.decoupling.independent_parts`) is estimated to be cheaper than
    solving the whole system: always when it solves no more parts than one (it only leaves
    states out), else when the eigendecomposition it saves, ``EIG_FLOPS (n³ − Σ nᵢ³)`` at
    :func:`gemm_rate`, exceeds ``PART_OVERHEAD_S`` per part beyond the first."""
    extra = len(parts.active) - 1
    if extra <= 0:
        return True
    return EIG_FLOPS * parts.cubic_saving / gemm_rate() > PART_OVERHEAD_S * extra


def _auto_by_parts(sys_: StateSpace, s: np.ndarray, info: dict, S, parts: Parts
                   ) -> tuple[np.ndarray, str]:
    """H (F, p, m) as the sum of the independent parts' responses, each part by the route
    :func:`route_costs` picks for it (:mod:`railrig.equations.decoupling`: exact, and the
    parts that carry no response are left out).  ``info`` gets the parts and, per part, its
    route, reason and estimates; the method is the parts' common route (``"modal+refined"``
    when some modal parts were refined and others not), else ``"mixed"``."""
    F, p, m = len(s), sys_.C.shape[0], sys_.B.shape[1]
    h = np.zeros((F, p, m), dtype=complex)
    whole = companion_form(sys_, S) if DERIVE_LEFT_VECTORS else None
    used, reasons, estimates = [], [], []
    size = np.zeros(p)                         # Σ over the parts of each output's largest |H|
    for k, idx in enumerate(parts.active):
        part = part_system(sys_, idx)
        sub = {}
        hk, route = _auto_route(part, s, sub, None if S is None else S[idx][:, idx],
                                None if whole is None else whole.part(idx))
        h += hk
        size += np.abs(hk).max(axis=(0, 2), initial=0.0)
        used.append(route)
        reasons.append(f"part {k + 1} ({len(idx)} states): {route}, {sub['route_reason']}")
        estimates.append(f"part {k + 1}: {sub['route_estimates']}")
    total = np.abs(h).max(axis=(0, 2), initial=0.0)
    if np.any(size > PART_CANCELLATION * total):
        # the parts' contributions cancel in some output: their errors (each within the
        # route's tolerance of its own size) need not be within it of the sum's
        o = int(np.argmax(size / np.maximum(total, np.finfo(float).tiny)))
        h, route = _auto_route(sys_, s, info, S)
        info["route_reason"] = (f"{parts.describe()}, but the parts' responses cancel in "
                                f"output '{sys_.outputs[o]}' (largest |H| {total[o]:.3g} "
                                f"against {size[o]:.3g} summed over the parts), so the whole "
                                f"system was solved: {info['route_reason']}")
        return h, route
    info["route_reason"] = "; ".join([parts.describe(), *reasons])
    info["route_estimates"] = "; ".join(estimates) or "none (no part carries a response)"
    info["parts"] = ", ".join(f"{len(idx)} states: {route}"
                              for idx, route in zip(parts.active, used, strict=True)) or "none"
    if not used:
        return h, "direct"
    if len(set(used)) == 1:
        return h, used[0]
    return h, "modal+refined" if all(r.startswith("modal") for r in used) else "mixed"


def _evaluate(sys_: StateSpace, s: np.ndarray, method: str) -> tuple[np.ndarray, str, dict]:
    """H at complex frequencies s → ((p, m, F) complex, method used, attributes saying why)."""
    s = np.asarray(s, dtype=complex).ravel()
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(map(repr, METHODS))}, got "
                         f"{method!r}")
    D, D1 = sys_.D, sys_.D1
    info = {"route_reason": f"method={method!r} requested"}
    if sys_.n_states == 0 or not sys_.inputs or not sys_.outputs:
        h = np.zeros((len(s), len(sys_.outputs), len(sys_.inputs)), dtype=complex)
        used = "direct"
        info["route_reason"] = "no states or no channels: H = D + s D1"
    elif method == "auto":
        # one CSR copy of A for the parts, the route choice, the companion-form check and the
        # products with A (each made its own: 4–5 ms apiece at 1 000 states, measured)
        S = sparse_copy(sys_.A)
        parts = independent_parts(sys_.A, sys_.B, sys_.C, S)
        if parts.split and parts_pay(parts):
            h, used = _auto_by_parts(sys_, s, info, S, parts)
        else:
            h, used = _auto_route(sys_, s, info, S)
    elif method == "modal":
        form, bal = modal_form(sys_)
        h, used = _h_modal(bal, s, form), "modal"
    elif method == "schur":
        h, used = _h_schur(_balanced(sys_), s), "schur"
    elif method in ("sparse", "banded"):
        h = _h_banded(sys_, s)
        if h is not None:
            used = "banded"
        elif method == "banded":
            raise AnalysisError(f"system '{sys_.name}': the half-bandwidth of A after reverse "
                                f"Cuthill–McKee reordering exceeds {BAND_MAX}; use "
                                "method='sparse' or 'auto'")
        else:
            h, used = _h_superlu(sys_, s), "sparse"
    else:
        h, used = _h_direct(sys_, s), "direct"
    h = np.transpose(h, (1, 2, 0))  # (p, m, F): a view; the modal route is laid out so
    # every route returns a fresh array: add the feed-throughs in place
    # only the non-zero entries (most channels have none; a full pass over h measured 0.9 ms
    # on the coach at 2000 frequencies)
    for o, i in zip(*np.nonzero(D), strict=True):
        h[o, i] += D[o, i]
    for o, i in zip(*np.nonzero(D1), strict=True):
        h[o, i] += D1[o, i] * s
    return h, used, info


def frequency_response(system: StateSpace | Model, frequency, *, inputs: Sequence[str] | None
                       = None, outputs: Sequence[str] | None = None,
                       method: str = "auto") -> FrequencyResponse:
    """The frequency-response matrix ``H(j2πf) = C (j2πf I − A)⁻¹ B + D + j2πf D1``.

    Parameters
    ----------
    system : StateSpace or Model
        The system (a model is turned into its state space at zero speed).
    frequency : array_like
        Frequencies, Hz (any order, any sign; 0 allowed unless A is singular).
    inputs, outputs : sequence of str, optional
        Labels to keep (all when ``None``); unknown names raise :class:`~railrig.LabelError`
        listing the valid ones.
    method : {"auto", "modal", "schur", "banded", "sparse", "direct"}
        Numerical route (see the module docstring); ``"auto"`` picks the cheapest by a cost
        model and records why in ``attrs["route_reason"]``.

    Returns
    -------
    FrequencyResponse
        Complex, dims (output, input, frequency); units output unit per input unit.

    Examples
    --------
    >>> import railrig
    >>> from railrig.analysis.frequency import frequency_response
    >>> frf = frequency_response(railrig.load_model("coach-on-stand"), [1.0, 2.0],
    ...                          inputs=["rig_z_1L"], outputs=["a_floor_mid_z"])
    >>> frf.data.dims
    ('output', 'input', 'frequency')
    """
    sys_ = as_system(system).select(inputs, outputs)
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    if f.ndim != 1:
        raise InputError(f"frequency must be one-dimensional, got shape {f.shape}")
    h, used, info = _evaluate(sys_, 2j * np.pi * f, method)
    return FrequencyResponse(label_response(sys_, h, "frequency", f, used, info))


@functools.lru_cache(maxsize=64)
def _channel_coords(outputs: tuple[str, ...], inputs: tuple[str, ...],
                    output_units: tuple[str, ...], input_units: tuple[str, ...]):
    """The output/input coordinates (variables and pandas indexes) of a system's channels,
    built once per label set: building them is most of the cost of labelling a result
    (~0.7 ms of 1.3 ms on the coach, measured)."""
    c = xr.Coordinates({"output": list(outputs), "input": list(inputs),
                        "output_units": ("output", list(output_units)),
                        "input_units": ("input", list(input_units))})
    return dict(c.variables), dict(c.xindexes)


def label_response(sys_, h: np.ndarray, axis: str, coord: np.ndarray,
                   used: str, info: dict | None = None) -> xr.DataArray:
    """The labelled (output, input, ``axis``) DataArray of a response ``h`` (p, m, F) of a
    system with ``outputs``, ``inputs``, ``output_units``, ``input_units`` and ``name``;
    ``attrs``: units, ``method`` = ``used``, the system's name and ``info``."""
    units = [f"{ou or '1'}/{iu or '1'}" for ou in sys_.output_units for iu in sys_.input_units]
    single = units[0] if len(set(units)) == 1 and units else MIXED_UNITS
    variables, indexes = _channel_coords(tuple(sys_.outputs), tuple(sys_.inputs),
                                         tuple(sys_.output_units), tuple(sys_.input_units))
    var = xr.Variable((axis,), coord, {"units": "Hz" if axis == "frequency" else "1/s"})
    index = xr.indexes.PandasIndex(pd.Index(coord, name=axis), axis)
    coords = xr.Coordinates(coords={**variables, axis: var}, indexes={**indexes, axis: index})
    return xr.DataArray(h, dims=("output", "input", axis), coords=coords, name="H",
                        attrs={"units": single, "method": used, "system": sys_.name,
                               **(info or {})})


def transfer_function(system: StateSpace | Model, s, *, inputs: Sequence[str] | None = None,
                      outputs: Sequence[str] | None = None,
                      method: str = "auto") -> xr.DataArray:
    """The transfer-function matrix ``H(s) = C (sI − A)⁻¹ B + D + s D1`` at complex ``s``.

    Parameters
    ----------
    s : complex array_like
        Laplace variable, 1/s (``s = j 2π f`` gives the frequency response).

    Returns
    -------
    xarray.DataArray
        Complex, dims (output, input, s), coord ``s`` (1/s).
    """
    sys_ = as_system(system).select(inputs, outputs)
    sv = np.atleast_1d(np.asarray(s, dtype=complex)).ravel()
    h, used, info = _evaluate(sys_, sv, method)
    return label_response(sys_, h, "s", sv, used, info)


def poles(system: StateSpace | Model) -> np.ndarray:
    """Eigenvalues of A (1/s), sorted by modulus then imaginary part."""
    lam = np.linalg.eigvals(as_system(system).A)
    order = np.lexsort((lam.imag, np.abs(lam)))
    return lam[order]


def transmission_zeros(system: StateSpace | Model, input: str, output: str, *,
                       infinite_tol: float = 1e-10) -> np.ndarray:
    """Zeros of one channel ``H_output,input(s)`` (1/s), sorted by modulus.

    The finite generalised eigenvalues of the Rosenbrock pencil::

        [[A − sI, b], [c, d + s d1]] ,

    i.e. ``eig([[A, b], [c, d]], [[I, 0], [0, −d1]])``.  Zeros at infinity (``β ≈ 0``, decided
    by ``|β| ≤ infinite_tol · |α|`` after normalisation) are dropped.  Uncontrollable or
    unobservable modes of the channel appear as zeros that cancel the matching poles.
    """
    sys_ = as_system(system)
    i = check_labels("input", [input], sys_.inputs)[0]
    o = check_labels("output", [output], sys_.outputs)[0]
    n = sys_.n_states
    a = np.zeros((n + 1, n + 1))
    e = np.zeros((n + 1, n + 1))
    a[:n, :n] = sys_.A
    a[:n, n] = sys_.B[:, i]
    a[n, :n] = sys_.C[o]
    a[n, n] = sys_.D[o, i]
    e[:n, :n] = np.eye(n)
    e[n, n] = -sys_.D1[o, i]
    # balance the magnitude of the border so that the infinite-eigenvalue test is scale-free
    scale = np.linalg.norm(sys_.A, 1) or 1.0
    bn = np.linalg.norm(a[:n, n]) or 1.0
    cn = np.linalg.norm(a[n, :n]) or 1.0
    a[:n, n] *= scale / bn
    a[n, :n] *= 1.0 / cn
    a[n, n] *= scale / (bn * cn)
    e[n, n] *= scale / (bn * cn)
    w = sla.eigvals(a, e, homogeneous_eigvals=True)
    alpha, beta = w[0], w[1]
    norm = np.hypot(np.abs(alpha), np.abs(beta))
    finite = np.abs(beta) > infinite_tol * scale * np.maximum(norm, 1e-300) / (1.0 + scale)
    finite &= np.abs(beta) > 0
    z = alpha[finite] / beta[finite]
    z = z[np.isfinite(z)]
    order = np.lexsort((z.imag, np.abs(z)))
    return z[order]


def singular_state_matrix(system: StateSpace | Model) -> bool:
    """True when ``A`` is singular to working accuracy (reciprocal 1-norm condition below
    ``1e3 · eps · n``): rigid-body modes or free integrators, so ``H(0)`` does not exist."""
    A = as_system(system).A
    n = A.shape[0]
    if not n:
        return False
    rc = 1.0 / np.linalg.cond(A) if np.all(np.isfinite(A)) else 0.0
    return bool(rc < 1e3 * np.finfo(float).eps * n)


def static_gain(system: StateSpace | Model, *, inputs: Sequence[str] | None = None,
                outputs: Sequence[str] | None = None) -> xr.DataArray:
    """``H(0) = D − C A⁻¹ B`` (real), dims (output, input).

    Raises
    ------
    AnalysisError
        When A is singular (rigid-body modes, free integrators): H(0) does not exist.
    """
    sys_ = as_system(system).select(inputs, outputs)
    A = sys_.A
    n = A.shape[0]
    if n:
        rc = 1.0 / np.linalg.cond(A) if np.all(np.isfinite(A)) else 0.0
        if rc < 1e3 * np.finfo(float).eps * n:
            raise AnalysisError(
                f"system '{sys_.name}': A is singular (reciprocal condition {rc:.3g}; "
                "rigid-body modes or integrators), so the static gain H(0) does not exist")
        g = sys_.D - sys_.C @ np.linalg.solve(A, sys_.B)
    else:
        g = sys_.D.copy()
    units = [f"{ou or '1'}/{iu or '1'}" for ou in sys_.output_units for iu in sys_.input_units]
    return xr.DataArray(
        g, dims=("output", "input"),
        coords={"output": list(sys_.outputs), "input": list(sys_.inputs)}, name="static_gain",
        attrs={"units": units[0] if units and len(set(units)) == 1 else MIXED_UNITS})
