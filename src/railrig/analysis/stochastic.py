"""Stochastic (spectral) response: output spectral density matrices and RMS values.

Convention (the one of the whole package, docs/theory/spectral-densities.md): one-sided
spectral densities over ``f ≥ 0`` (unit²/Hz), Bendat & Piersol's ``G_ab = (2/T) E[A* B]``
(row a, column b; what ``scipy.signal.csd(a, b)`` and :mod:`railrig.identification.welch`
return), so
for ``Y = H U``::

    G_yy(f) = H(j2πf)* G_uu(f) H(j2πf)ᵀ .

The variance of an output is ``∫₀^∞ G_yy df``.

Delayed copies of one signal (a track profile reaching successive wheelsets ``Δx`` apart,
or stand actuators driven to imitate running at speed ``V``): with ``u_i(t) = w(t − τ_i)``,
``U_i = W e^{−j2πfτ_i}``, hence ``G_uu,ij = G_ww e^{−j2πf(τ_j − τ_i)}`` — see ``delays``.

For white noise the output covariance is exact from the Lyapunov equation
``A P + P Aᵀ + B W Bᵀ = 0`` with ``W`` the two-sided intensity; a one-sided PSD level ``G``
(unit²/Hz) corresponds to ``W = G/2``.  Outputs with a direct feed-through ``D`` or ``D1`` of
a white-noise input have infinite variance.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import xarray as xr

from ..equations.spectrum import require_asymptotic_stability
from ..equations.statespace import StateSpace, as_system
from ..errors import InputError, ModelError, check_labels
from ..model import Model
from .frequency import frequency_response

__all__ = ["SpectralResponse", "output_psd", "rms_white_noise_lyapunov", "input_spectral_matrix",
           "input_positions", "track_delays"]


def _trapezoid(y: np.ndarray, x: np.ndarray, axis: int = -1) -> np.ndarray:
    return np.trapezoid(y, x, axis=axis)


@dataclass(frozen=True, eq=False)
class SpectralResponse:
    """Output spectral density matrix over frequency.

    Attributes
    ----------
    data : xarray.DataArray
        Complex, dims ``("output", "output_col", "frequency")``, ``attrs["units"]`` unit²/Hz
        per (row, column) output pair (``output_units`` coord).
    """

    data: xr.DataArray

    @property
    def frequency(self) -> np.ndarray:
        return self.data.coords["frequency"].values

    @property
    def outputs(self) -> tuple[str, ...]:
        return tuple(str(v) for v in self.data.coords["output"].values)

    @property
    def psd(self) -> xr.DataArray:
        """Auto spectra (real, ≥ 0), dims (output, frequency), unit²/Hz."""
        vals = np.real(np.einsum("iif->if", self.data.values))
        units = [f"({u or '1'})^2/Hz" for u in self.data.coords["output_units"].values]
        return xr.DataArray(np.maximum(vals, 0.0), dims=("output", "frequency"),
                            coords={"output": list(self.outputs), "frequency": self.frequency,
                                    "units": ("output", units)}, name="psd",
                            attrs={"units": "unit^2/Hz (see coord units)"})

    def rms(self) -> xr.DataArray:
        """RMS by trapezoidal integration of the auto spectra over the frequency grid, dims
        (output); units the outputs'.  Accuracy depends on the grid resolving the peaks."""
        var = _trapezoid(self.psd.values, self.frequency, axis=-1)
        return xr.DataArray(np.sqrt(np.maximum(var, 0.0)), dims=("output",),
                            coords={"output": list(self.outputs),
                                    "units": ("output", list(self.data.coords[
                                        "output_units"].values))},
                            name="rms", attrs={"units": "see coord units"})

    def table(self) -> str:
        r = self.rms()
        lines = [f"{'output':<28} {'rms':>14}  unit", "-" * 52]
        for name, val, unit in zip(r.coords["output"].values, r.values,
                                   r.coords["units"].values, strict=True):
            lines.append(f"{name!s:<28} {val:14.6g}  {unit}")
        f = self.frequency
        lines.append(f"(integrated over {f[0]:g} … {f[-1]:g} Hz, {len(f)} points)")
        return "\n".join(lines)

    def to_rows(self) -> list[dict[str, Any]]:
        p = self.psd
        return [{"output": o, "frequency_hz": float(f), "psd": float(p.values[i, k])}
                for i, o in enumerate(self.outputs) for k, f in enumerate(self.frequency)]


def input_spectral_matrix(inputs: Sequence[str], frequency, input_psd, *,
                          delays: Mapping[str, float] | Sequence[float] | None = None
                          ) -> np.ndarray:
    """The input spectral density matrix ``G_uu[i, j] = (2/T) E[U_i* U_j]`` (m, m, F) of the
    named inputs (the convention of the module docstring).

    ``input_psd`` is
    * a callable ``f -> PSD`` or an array over ``frequency``: ONE signal common to all the
      inputs (fully coherent), each delayed by ``delays[input]`` (s, default 0);
    * a mapping ``{input: callable or array}``: independent signals (diagonal ``G_uu``), with
      optional delays (which then do not matter for auto spectra);
    * an array (m, m, F): the full matrix (then delays are applied on top).
    """
    inputs = list(inputs)
    f = np.asarray(frequency, dtype=float)
    m, F = len(inputs), len(f)

    def values(src) -> np.ndarray:
        v = src(f) if callable(src) else np.asarray(src, dtype=float)
        v = np.broadcast_to(np.asarray(v, dtype=float), (F,))
        if np.any(v < 0):
            raise InputError("an input PSD must be ≥ 0")
        return v

    if isinstance(input_psd, Mapping):
        check_labels("input", list(input_psd), inputs)
        S = np.zeros((m, m, F), dtype=complex)
        for name, src in input_psd.items():
            i = inputs.index(name)
            S[i, i] = values(src)
    elif callable(input_psd) or np.ndim(input_psd) <= 1:
        S = np.broadcast_to(values(input_psd), (m, m, F)).astype(complex)
    else:
        S = np.asarray(input_psd, dtype=complex)
        if S.shape != (m, m, F):
            raise InputError(f"input spectral matrix must have shape {(m, m, F)}, got {S.shape}")
    if delays is not None:
        if isinstance(delays, Mapping):
            check_labels("input", list(delays), inputs)
            tau = np.array([float(delays.get(n, 0.0)) for n in inputs])
        else:
            tau = np.asarray(delays, dtype=float)
            if tau.shape != (m,):
                raise InputError(f"delays must give one value per input ({m}), got {tau.shape}")
        ph = np.exp(-2j * np.pi * f[None, :] * tau[:, None])          # (m, F): U_i = W ph_i
        S = np.conj(ph)[:, None, :] * S * ph[None, :, :]              # E[U_i* U_j]
    return S


def output_psd(system: StateSpace | Model, input_psd: Callable | np.ndarray | Mapping,
               frequency, *, delays: Mapping[str, float] | Sequence[float] | None = None,
               inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
               method: str = "auto") -> SpectralResponse:
    """Output spectral density matrix ``G_yy = H* G_uu Hᵀ`` (``G_ab = (2/T) E[A* B]``).

    Parameters
    ----------
    system : StateSpace or Model
    input_psd : callable, array or mapping
        See :func:`input_spectral_matrix` (one-sided, unit²/Hz).
    frequency : array_like
        Hz, increasing (the RMS integrates over this grid).
    delays : mapping or sequence, optional
        Seconds per input: ``u_i(t) = w(t − τ_i)``; e.g. wheelset ``i`` at ``x_i`` behind the
        first at speed V: ``τ_i = x_i / V``.
    inputs, outputs : sequence of str, optional
        The inputs driven (all by default) and the outputs wanted.

    Returns
    -------
    SpectralResponse
    """
    sys_ = as_system(system).select(inputs, outputs)
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    H = frequency_response(sys_, f, method=method).values            # (p, m, F)
    S = input_spectral_matrix(sys_.inputs, f, input_psd, delays=delays)
    # G_yy[i, j] = Σ_mn H_im* G_uu[m, n] H_jn
    HS = np.einsum("imf,mnf->inf", np.conj(H), S)
    Syy = np.einsum("inf,jnf->ijf", HS, H)
    da = xr.DataArray(
        Syy, dims=("output", "output_col", "frequency"),
        coords={"output": list(sys_.outputs), "output_col": list(sys_.outputs),
                "frequency": f, "output_units": ("output", list(sys_.output_units))},
        name="G_yy", attrs={"units": "output unit^2/Hz", "system": sys_.name})
    da.coords["frequency"].attrs["units"] = "Hz"
    return SpectralResponse(da)


def rms_white_noise_lyapunov(system: StateSpace | Model, intensity, *,
                             inputs: Sequence[str] | None = None,
                             outputs: Sequence[str] | None = None) -> xr.DataArray:
    """Exact output RMS for white-noise inputs, from ``A P + P Aᵀ + B W Bᵀ = 0``.

    Parameters
    ----------
    intensity : float, array (m,) or array (m, m)
        ONE-SIDED PSD level(s) ``G`` of the inputs, unit²/Hz (the same convention as
        :func:`output_psd`); independent inputs for a scalar or vector.  The two-sided
        intensity is ``W = G / 2``.

    Returns
    -------
    xarray.DataArray
        Dims (output); ``inf`` for outputs with direct feed-through (``D`` or ``D1`` ≠ 0) of a
        driven input — white noise passed straight through has infinite variance; their names
        are in ``attrs["infinite"]``.

    Raises
    ------
    AnalysisError
        If A is not asymptotically stable by :mod:`railrig.equations.spectrum` (no stationary
        response).
    """
    sys_ = as_system(system).select(inputs, outputs)
    m = len(sys_.inputs)
    G = np.asarray(intensity, dtype=float)
    if G.ndim == 0:
        G = np.eye(m) * float(G)
    elif G.ndim == 1:
        if G.shape != (m,):
            raise InputError(f"intensity needs {m} values (one per input), got {G.shape}")
        G = np.diag(G)
    elif G.shape != (m, m):
        raise InputError(f"intensity matrix must be {m}×{m}, got {G.shape}")
    # the one definition of stability (railrig.equations.spectrum): every eigenvalue left of the
    # imaginary axis by more than its rounding bound
    require_asymptotic_stability(sys_, "a white-noise response has a stationary RMS only "
                                       "for an asymptotically stable system")
    W = G / 2.0
    P = sla.solve_continuous_lyapunov(sys_.A, -(sys_.B @ W @ sys_.B.T))
    P = 0.5 * (P + P.T)
    var = np.einsum("ij,jk,ik->i", sys_.C, P, sys_.C)
    driven = np.diag(G) > 0
    direct = (np.any(sys_.D[:, driven] != 0, axis=1) | np.any(sys_.D1[:, driven] != 0, axis=1))
    rms = np.where(direct, np.inf, np.sqrt(np.maximum(var, 0.0)))
    infinite = [o for o, d in zip(sys_.outputs, direct, strict=True) if d]
    return xr.DataArray(rms, dims=("output",),
                        coords={"output": list(sys_.outputs),
                                "units": ("output", list(sys_.output_units))},
                        name="rms", attrs={"units": "see coord units", "infinite": infinite,
                                           "note": "inf: direct feed-through of white noise"
                                           if infinite else ""})


def input_positions(model: Model) -> dict[str, float]:
    """Longitudinal position x (m) of every displacement input, from the element (or bushing)
    that attaches to it (its ``point`` or the point on the input's side)."""
    names = {i.name for i in model.inputs if i.type == "displacement"}
    out: dict[str, float] = {}
    for e in model.elements:
        for side, pt in (("body_i", "point_i"), ("body_j", "point_j")):
            base = getattr(e, side, None)
            if base in names and base not in out:
                p = getattr(e, pt, None) or getattr(e, "point", None)
                if p is not None:
                    out[base] = float(p[0])
    return out


def track_delays(model: Model, speed: float, inputs: Sequence[str] | None = None
                 ) -> dict[str, float]:
    """Delays ``τ_i = (x_front − x_i) / V`` (s) of the displacement inputs (and of the command
    inputs of an ``actuators:`` section, at the actuator's ``point``) of a vehicle running
    towards +x at ``speed`` V (m/s): the front-most input meets the profile first (τ = 0).

    Raises
    ------
    ModelError
        If the speed is not positive or an input has no known position.
    """
    if not speed > 0:
        raise InputError(f"speed must be > 0 m/s (got {speed})")
    pos = input_positions(model)
    for act in (model.extensions or {}).get("actuators", ()) or ():  # servo-hydraulic commands
        pos.setdefault(act.command, float(act.point[0]))
    names = list(inputs) if inputs is not None else list(pos)
    missing = [n for n in names if n not in pos]
    if missing:
        raise ModelError("no position known for input(s) " + ", ".join(f"'{n}'" for n in missing)
                         + " (only displacement inputs attached by an element have one)")
    if not names:
        raise ModelError(f"model '{model.name}' has no displacement or actuator command input "
                         "with a known position: nothing to delay")
    front = max(pos[n] for n in names)
    return {n: (front - pos[n]) / speed for n in names}
