"""FRF estimators and coherences from a spectral matrix (multiple-input/output relations).

From the Welch matrix :math:`G` of :func:`railrig.identification.welch.spectral_matrix`
(:math:`G_{ab} = (2/T) E[A^* B]` at row a, column b): the frequency-response estimators H1, H2,
Hv (total least squares) and Hr (drive-referenced), the ordinary, multiple, partial (classical,
order-free) and conditioned coherences, the conditioned spectral matrices and the coherent
output spectrum.

With the convention of :mod:`railrig.identification.welch` a system :math:`y = H x` gives
:math:`G_{xy} = H G_{xx}` and :math:`G_{yx} = H^* G_{xx}`; in matrix form, with :math:`x` the
vector of q inputs and :math:`y` the vector of p outputs, :math:`Y = H X` and
:math:`G_{xy} = G_{xx} H^T`.  The matrices :math:`S_{ab} = E[a b^H]` of the engineering
literature are :math:`S_{ab} = G_{ba}^T`, so that :math:`H_1 = S_{yx} S_{xx}^{-1}` is computed
as :math:`H_1^T = G_{xx}^{-1} G_{xy}`.  Frequency response functions carry the dims
``("output", "input", "frequency")`` and the unit (output unit)/(input unit).

Bins where a needed auto-spectrum is rounding noise (below
:data:`~railrig.identification.welch.NOISE_FLOOR` of its peak) or a matrix to be inverted is
numerically singular (reciprocal condition number of the matrix scaled to unit diagonal below
:data:`~railrig.identification.welch.SINGULAR_RCOND`) are NaN rather than rounding noise.

Reference: J. S. Bendat and A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
4th ed., Wiley, 2010, chapter 7 (multiple-input/output relationships).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import xarray as xr

from ..errors import InputError, check_labels
from .welch import (
    SINGULAR_RCOND,
    above_noise,
    as_labels,
    auto_spectra,
    carried_attrs,
    channel_indices,
    channel_names,
    matrix_block,
)

__all__ = [
    "frf_h1",
    "frf_h2",
    "frf_hv",
    "frf_hr",
    "ordinary_coherence",
    "multiple_coherence",
    "conditioned_spectra",
    "partial_coherence",
    "conditioned_coherence",
    "partial_coherence_order_free",
    "coherent_output_spectrum",
]


def _scales(spectra: xr.DataArray, idx: list[int]) -> np.ndarray:
    """(frequency, len(idx)) square roots of the auto-spectra, for equilibration."""
    auto = auto_spectra(spectra)[idx]
    return np.sqrt(np.maximum(auto, np.finfo(float).tiny)).T


def _solve(
    A: np.ndarray, B: np.ndarray, row_scale: np.ndarray, col_scale: np.ndarray,
    ok: np.ndarray,
) -> np.ndarray:
    """Solve A X = B per frequency; NaN where A (scaled to unit diagonal) is singular.

    A (F, n, n), B (F, n, k), row_scale/col_scale (F, n), ok (F,) bins allowed at all.
    """
    scaled = A / (row_scale[:, :, None] * col_scale[:, None, :])
    sv = np.linalg.svd(scaled, compute_uv=False)
    good = ok & (sv[:, -1] > SINGULAR_RCOND * sv[:, 0])
    eye = np.broadcast_to(np.eye(A.shape[1], dtype=A.dtype), A.shape)
    safe = np.where(good[:, None, None], A, eye)
    X = np.linalg.solve(safe, B)
    X[~good] = np.nan
    return X


def _frf_array(
    spectra: xr.DataArray, H: np.ndarray, inputs: list[str], outputs: list[str], name: str,
    long_name: str,
) -> xr.DataArray:
    """Wrap (output, input, frequency) values with labels and units."""
    channels = channel_names(spectra)
    units = [str(u) for u in spectra["row_units"].values]
    unit_of = dict(zip(channels, units, strict=True))
    return xr.DataArray(
        H,
        dims=("output", "input", "frequency"),
        coords={
            "output": outputs,
            "input": inputs,
            "frequency": spectra["frequency"],
            "output_units": ("output", [unit_of[o] for o in outputs]),
            "input_units": ("input", [unit_of[i] for i in inputs]),
        },
        name=name,
        attrs={"long_name": long_name, "units": "(output unit)/(input unit)",
               **carried_attrs(spectra)},
    )


def frf_h1(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """H1 estimate :math:`H_1 = S_{yx} S_{xx}^{-1}`, i.e. :math:`H_1^T = G_{xx}^{-1} G_{xy}`.

    Least squares with noise on the outputs only: unbiased by uncorrelated output noise,
    biased low (in magnitude) by input noise.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`, containing the inputs
        and outputs.
    inputs : sequence of str
        The q measured input channels.
    outputs : sequence of str
        The p output channels.

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``, in (output unit)/(input unit).
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    valid = above_noise(spectra)
    ok = valid[ix].all(axis=0)
    sx = _scales(spectra, ix)
    HT = _solve(matrix_block(spectra, ix, ix), matrix_block(spectra, ix, iy), sx, sx,
                ok)  # (F, q, p)
    H = np.moveaxis(HT, 0, -1).transpose(1, 0, 2)  # (p, q, F)
    H = np.where(valid[iy][:, None, :], H, np.nan)
    return _frf_array(spectra, H, inputs, outputs, "H1", "H1 frequency response estimate")


def frf_h2(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """H2 estimate :math:`H_2 = S_{yy} S_{xy}^{-1}`, i.e. :math:`H_2^T = G_{yx}^{-1} G_{yy}`.

    Least squares with noise on the inputs only: unbiased by uncorrelated input noise,
    biased high (in magnitude) by output noise.  Defined for a single input, output by
    output, as :math:`H_2 = G_{yy}/G_{yx}` (note :math:`G_{yx}`, not :math:`G_{xy}`: with
    :math:`G_{ab} = E[A^* B]`, :math:`G_{yy}/G_{xy} = H^*`), and for as many outputs as
    inputs (p = q) as the matrix formula.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        The q input and p output channels; q = 1 or p = q.

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``.

    Raises
    ------
    InputError
        If q > 1 and p != q (H2 is not defined).
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    q, p = len(ix), len(iy)
    valid = above_noise(spectra)
    if q == 1:
        # Output by output: 1x1 systems G_yx h = G_yy, batched over (frequency, output).
        G = spectra.values
        Gyx = G[iy, ix[0]]  # (p, F)
        Gyy = np.real(G[iy, iy])  # (p, F)
        scale = np.sqrt(np.maximum(Gyy, np.finfo(float).tiny) * np.maximum(
            np.real(G[ix[0], ix[0]]), np.finfo(float).tiny))
        good = valid[iy] & valid[ix[0]] & (np.abs(Gyx) > SINGULAR_RCOND * scale)
        with np.errstate(divide="ignore", invalid="ignore"):
            H = np.where(good, Gyy / np.where(good, Gyx, 1.0), np.nan)
        return _frf_array(spectra, H[:, None, :], inputs, outputs, "H2",
                          "H2 frequency response estimate")
    if p != q:
        raise InputError(
            f"H2 needs one input or as many outputs as inputs; got {q} inputs, {p} outputs"
        )
    ok = valid[ix].all(axis=0) & valid[iy].all(axis=0)
    HT = _solve(matrix_block(spectra, iy, ix), matrix_block(spectra, iy, iy),
                _scales(spectra, iy), _scales(spectra, ix), ok)  # (F, q, p)
    return _frf_array(spectra, np.moveaxis(HT, 0, -1).transpose(1, 0, 2), inputs, outputs,
                      "H2", "H2 frequency response estimate")


def _augmented(spectra: xr.DataArray, ix: list[int], iy: list[int]) -> np.ndarray:
    """(output, frequency, q+1, q+1) matrices G_zz, z = (inputs..., output)."""
    return np.stack([matrix_block(spectra, ix + [j], ix + [j]) for j in iy])


def frf_hv(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Hv (total least squares) estimate, output by output.

    For each output y the eigenvector u of the smallest eigenvalue of the augmented matrix
    :math:`G_{zz}`, :math:`z = (x_1 \\dots x_q, y)`, gives :math:`H = -u_{1..q}/u_{q+1}`.
    Hv assumes noise of equal spectral density on every input and the output *in the
    recording's units*, so it depends on those units; it lies between H1 and H2.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        The q input and p output channels.

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``.
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    q = len(ix)
    valid = above_noise(spectra)
    Gzz = _augmented(spectra, ix, iy)
    Gzz = 0.5 * (Gzz + np.conj(np.swapaxes(Gzz, -1, -2)))  # exactly Hermitian for eigh
    _, vectors = np.linalg.eigh(Gzz)
    u = vectors[..., 0]  # (p, F, q+1), eigenvalues ascending
    last = u[..., q]
    good = (np.abs(last) > SINGULAR_RCOND) & valid[ix].all(axis=0)[None, :] & valid[iy]
    with np.errstate(divide="ignore", invalid="ignore"):
        H = -u[..., :q] / np.where(good, last, 1.0)[..., None]  # (p, F, q)
    H[~good] = np.nan
    return _frf_array(spectra, np.moveaxis(H, 1, -1), inputs, outputs, "Hv",
                      "Hv (total least squares) frequency response estimate")


def frf_hr(
    spectra: xr.DataArray,
    inputs: Sequence[str],
    outputs: Sequence[str],
    drives: Sequence[str],
) -> xr.DataArray:
    """Hr estimate with drive (reference) signals: :math:`H_r = S_{yr} S_{xr}^{-1}`.

    Computed as :math:`H_r^T = G_{rx}^{-1} G_{ry}`.  With closed-loop or servo-hydraulic
    actuators the measured inputs x contain noise and feedback but the drive signals r are
    clean; since only the parts of x and y coherent with r enter, Hr is unbiased by noise on
    both the inputs and the outputs that is uncorrelated with r.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`, containing inputs,
        outputs and drives.
    inputs, outputs : sequence of str
        The q input and p output channels.
    drives : sequence of str
        The q drive channels (as many as inputs, and independent).

    Returns
    -------
    xarray.DataArray
        Complex, dims ``("output", "input", "frequency")``.

    Raises
    ------
    InputError
        If the number of drives differs from the number of inputs.
    """
    inputs, outputs, drives = as_labels(inputs), as_labels(outputs), as_labels(drives)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    ir = channel_indices(spectra, drives, "drive")
    if len(ir) != len(ix):
        raise InputError(f"Hr needs as many drives as inputs; got {len(ir)} drives, "
                         f"{len(ix)} inputs")
    valid = above_noise(spectra)
    ok = valid[ix].all(axis=0) & valid[ir].all(axis=0) & valid[iy].all(axis=0)
    HT = _solve(matrix_block(spectra, ir, ix), matrix_block(spectra, ir, iy),
                _scales(spectra, ir), _scales(spectra, ix), ok)  # (F, q, p)
    out = _frf_array(spectra, np.moveaxis(HT, 0, -1).transpose(1, 0, 2), inputs, outputs,
                     "Hr", "Hr (drive-referenced) frequency response estimate")
    out.attrs["drives"] = ",".join(drives)
    return out


def _coherence_array(
    spectra: xr.DataArray, values: np.ndarray, outputs: list[str], inputs: list[str] | None,
    name: str, long_name: str,
) -> xr.DataArray:
    if inputs is None:
        dims: tuple[str, ...] = ("output", "frequency")
        coords: dict[str, Any] = {"output": outputs, "frequency": spectra["frequency"]}
    else:
        dims = ("output", "input", "frequency")
        coords = {"output": outputs, "input": inputs, "frequency": spectra["frequency"]}
    return xr.DataArray(values, dims=dims, coords=coords, name=name,
                        attrs={"long_name": long_name, "units": "1", **carried_attrs(spectra)})


def ordinary_coherence(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Ordinary coherence :math:`\\gamma^2_{iy} = |G_{iy}|^2/(G_{ii} G_{yy})`.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        Input and output channels.

    Returns
    -------
    xarray.DataArray
        Real in [0, 1], dims ``("output", "input", "frequency")``.
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    G = spectra.values
    auto = auto_spectra(spectra)
    valid = above_noise(spectra)
    cross = G[np.ix_(iy, ix)]  # (p, q, F) = G_yi = conj(G_iy), same magnitude
    good = valid[iy][:, None, :] & valid[ix][None, :, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma2 = np.abs(cross) ** 2 / (auto[iy][:, None, :] * auto[ix][None, :, :])
    gamma2[~good] = np.nan
    return _coherence_array(spectra, gamma2, outputs, inputs, "ordinary_coherence",
                            "ordinary coherence")


def _inverse_augmented(spectra: xr.DataArray, ix: list[int], iy: list[int]):
    """(g, good): inverses (p, F, q+1, q+1) of the augmented matrices and where defined."""
    Gzz = _augmented(spectra, ix, iy)
    scale = np.sqrt(np.maximum(np.real(np.einsum("...ii->...i", Gzz)), np.finfo(float).tiny))
    scaled = Gzz / (scale[..., :, None] * scale[..., None, :])
    sv = np.linalg.svd(scaled, compute_uv=False)
    valid = above_noise(spectra)
    good = (sv[..., -1] > SINGULAR_RCOND * sv[..., 0]) & valid[ix].all(axis=0) & valid[iy]
    eye = np.broadcast_to(np.eye(len(ix) + 1), scaled.shape)
    inv_scaled = np.linalg.inv(np.where(good[..., None, None], scaled, eye))
    g = inv_scaled / (scale[..., :, None] * scale[..., None, :])
    return g, good


def multiple_coherence(
    spectra: xr.DataArray,
    inputs: Sequence[str],
    outputs: Sequence[str],
    *,
    method: Literal["direct", "inverse"] = "direct",
) -> xr.DataArray:
    """Multiple coherence of each output with all the inputs.

    ``method="direct"``: :math:`\\gamma^2_{y:x} = G_{xy}^H G_{xx}^{-1} G_{xy} / G_{yy}`;
    ``method="inverse"``: :math:`1 - 1/(G_{yy} G^{yy})` with :math:`G^{yy}` the (y, y)
    element of the inverse of the augmented matrix :math:`G_{zz}`, z = (x, y).  The two are
    equal in exact arithmetic.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        Input and output channels.
    method : {"direct", "inverse"}, optional
        Which formula.

    Returns
    -------
    xarray.DataArray
        Real in [0, 1], dims ``("output", "frequency")``.  NaN where the inputs are
        (numerically) linearly dependent.
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    auto = auto_spectra(spectra)[iy]  # (p, F)
    if method == "direct":
        valid = above_noise(spectra)
        ok = valid[ix].all(axis=0)
        sx = _scales(spectra, ix)
        Gxy = matrix_block(spectra, ix, iy)  # (F, q, p)
        solved = _solve(matrix_block(spectra, ix, ix), Gxy, sx, sx, ok)
        quad = np.real(np.sum(np.conj(Gxy) * solved, axis=1)).T  # (p, F)
        with np.errstate(divide="ignore", invalid="ignore"):
            gamma2 = quad / auto
        gamma2[~valid[iy]] = np.nan
    elif method == "inverse":
        g, good = _inverse_augmented(spectra, ix, iy)
        with np.errstate(divide="ignore", invalid="ignore"):
            gamma2 = 1.0 - 1.0 / (auto * np.real(g[..., -1, -1]))
        gamma2[~good] = np.nan
    else:
        raise InputError(f"method must be 'direct' or 'inverse', got {method!r}")
    return _coherence_array(spectra, gamma2, outputs, None, "multiple_coherence",
                            "multiple coherence with all inputs")


def conditioned_spectra(spectra: xr.DataArray, order: Sequence[str]) -> xr.DataArray:
    """Spectral matrices conditioned on the first r channels of ``order``, r = 0 .. len.

    The Bendat & Piersol recursion (Random Data, 4th ed., section 7.3): removing the linear
    effect of channel r from all others,

    .. math:: G_{ij\\cdot r!} = G_{ij\\cdot(r-1)!} - L_{rj} G_{ir\\cdot(r-1)!},\\qquad
              L_{rj} = G_{rj\\cdot(r-1)!} / G_{rr\\cdot(r-1)!}.

    Rows and columns of channels already removed become zero.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    order : sequence of str
        The channels to remove, first to last (usually the inputs, in a chosen order).

    Returns
    -------
    xarray.DataArray
        Dims ``("conditioned_on", "row", "column", "frequency")``; ``conditioned_on`` = r
        is the number of channels removed, with coordinate ``removed`` naming the r-th
        (``""`` for r = 0).  NaN from the step at which a removed channel has nothing left
        (it is fully coherent with the channels removed before it).
    """
    order = as_labels(order)
    idx = check_labels("channel", order, channel_names(spectra))
    if len(set(order)) != len(order):
        raise InputError(f"order must not repeat channels, got {order}")
    C = spectra.values.copy()
    auto0 = auto_spectra(spectra)
    valid = above_noise(spectra)
    steps = [C.copy()]
    for r in idx:
        Grr = np.real(C[r, r])
        good = valid[r] & (Grr > SINGULAR_RCOND * auto0[r])
        with np.errstate(divide="ignore", invalid="ignore"):
            L = C[r, :, :] / np.where(good, Grr, 1.0)  # (column, F): L_rj
        C = C - C[:, r, None, :] * L[None, :, :]
        C[:, :, ~good] = np.nan
        C[r, :, good] = 0.0
        C[:, r, good] = 0.0
        steps.append(C.copy())
    return xr.DataArray(
        np.stack(steps),
        dims=("conditioned_on", "row", "column", "frequency"),
        coords={
            "conditioned_on": np.arange(len(idx) + 1),
            "removed": ("conditioned_on", [""] + order),
            **{k: spectra.coords[k] for k in ("row", "column", "frequency",
                                               "row_units", "column_units")},
        },
        name="conditioned_spectra",
        attrs={**spectra.attrs, "long_name": "conditioned cross-spectral density matrices"},
    )


def _partial_terms(spectra: xr.DataArray, inputs: list[str], outputs: list[str]):
    """(|G_iy.(i-1)!|^2, G_ii.(i-1)!, G_yy.(i-1)!) arrays (p, q, F) in the inputs' order."""
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    conditioned = conditioned_spectra(spectra, inputs).values  # (q+1, m, m, F)
    cross = np.stack([np.abs(conditioned[k][iy, ix[k]]) ** 2 for k in range(len(ix))], axis=1)
    Gii = np.stack([np.real(conditioned[k][ix[k], ix[k]]) for k in range(len(ix))])  # (q, F)
    Gyy = np.stack([np.real(conditioned[k][iy, iy]) for k in range(len(ix))], axis=1)
    return cross, np.broadcast_to(Gii[None], cross.shape), Gyy


def _ordered_coherence(spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str], *,
                       conditioned_output: bool) -> xr.DataArray:
    """|G_iy.(i-1)!|^2 / (G_ii.(i-1)! G_yy.(i-1)!) (``conditioned_output``: the classical
    partial coherence) or / (G_ii.(i-1)! G_yy) (the conditioned input against the total
    output), the inputs conditioned in the order given."""
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    cross, Gii, Gyy = _partial_terms(spectra, inputs, outputs)
    if not conditioned_output:
        iy = channel_indices(spectra, outputs, "output")
        Gyy = np.where(above_noise(spectra)[iy], auto_spectra(spectra)[iy], np.nan)[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma2 = cross / (Gii * Gyy)
    if conditioned_output:
        name, long_name = ("partial_coherence",
                           "partial coherence, conditioned on the preceding inputs")
    else:
        name, long_name = ("conditioned_coherence",
                           "coherence of the conditioned input with the total output")
    out = _coherence_array(spectra, gamma2, outputs, inputs, name, long_name)
    out.attrs["input_order"] = ",".join(inputs)
    return out


def partial_coherence(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Classical partial coherence in the stated input order.

    :math:`\\gamma^2_{iy\\cdot(i-1)!} = |G_{iy\\cdot(i-1)!}|^2 /
    (G_{ii\\cdot(i-1)!} G_{yy\\cdot(i-1)!})`: input i and the output, both with the linear
    effects of inputs 1 .. i-1 (in the order of ``inputs``) removed.  The first equals the
    ordinary coherence, and :math:`1 - \\gamma^2_{y:x} = \\prod_i (1 - \\gamma^2_{iy\\cdot(i-1)!})`.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs : sequence of str
        The inputs, in the conditioning order.
    outputs : sequence of str
        Output channels.

    Returns
    -------
    xarray.DataArray
        Real, dims ``("output", "input", "frequency")``.
    """
    return _ordered_coherence(spectra, inputs, outputs, conditioned_output=True)


def conditioned_coherence(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Coherence of each conditioned input with the total output.

    :math:`|G_{iy\\cdot(i-1)!}|^2/(G_{ii\\cdot(i-1)!} G_{yy})`: the fraction of the output
    spectrum coherent with the part of input i not coherent with inputs 1 .. i-1 (in the
    order of ``inputs``).  They sum over the inputs to the multiple coherence; times
    :math:`G_{yy}` they split the coherent output spectrum by input.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs : sequence of str
        The inputs, in the conditioning order.
    outputs : sequence of str
        Output channels.

    Returns
    -------
    xarray.DataArray
        Real, dims ``("output", "input", "frequency")``.
    """
    return _ordered_coherence(spectra, inputs, outputs, conditioned_output=False)


def partial_coherence_order_free(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Partial coherence of each input with the output given *all* other inputs.

    :math:`|g^{iy}|^2/(g^{ii} g^{yy})` with :math:`g = G_{zz}^{-1}`, z = (x, y): the same as
    the classical partial coherence with input i conditioned last, whatever the order of the
    others.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        Input and output channels.

    Returns
    -------
    xarray.DataArray
        Real, dims ``("output", "input", "frequency")``.
    """
    inputs, outputs = as_labels(inputs), as_labels(outputs)
    ix, iy = channel_indices(spectra, inputs, "input"), channel_indices(spectra, outputs, "output")
    g, good = _inverse_augmented(spectra, ix, iy)  # (p, F, q+1, q+1)
    q = len(ix)
    diag = np.real(np.einsum("...ii->...i", g))
    with np.errstate(divide="ignore", invalid="ignore"):
        gamma2 = np.abs(g[..., :q, q]) ** 2 / (diag[..., :q] * diag[..., q:])  # (p, F, q)
    gamma2[~good] = np.nan
    return _coherence_array(spectra, np.moveaxis(gamma2, 1, -1), outputs, inputs,
                            "partial_coherence_order_free",
                            "partial coherence, conditioned on all other inputs")


def coherent_output_spectrum(
    spectra: xr.DataArray, inputs: Sequence[str], outputs: Sequence[str]
) -> xr.DataArray:
    """Coherent output spectrum :math:`G_{vv} = \\gamma^2_{iy} G_{yy}`, per output and input.

    Parameters
    ----------
    spectra : xarray.DataArray
        From :func:`~railrig.identification.welch.spectral_matrix`.
    inputs, outputs : sequence of str
        Input and output channels.

    Returns
    -------
    xarray.DataArray
        Real, dims ``("output", "input", "frequency")``, in (output unit)²/Hz.
    """
    gamma2 = ordinary_coherence(spectra, inputs, outputs)
    iy = channel_indices(spectra, as_labels(outputs), "output")
    out = gamma2 * auto_spectra(spectra)[iy][:, None, :]
    out.name = "coherent_output_spectrum"
    out.attrs.update(long_name="coherent output spectrum", units="(output unit)^2/Hz")
    return out
