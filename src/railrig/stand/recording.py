"""Recording a simulated stand test: the sampling model of the acquisition system.

:func:`record` turns drive sequences into the recording of a test described by a
:class:`~railrig.stand.testing.TestDescription`: an :class:`xarray.Dataset` over ``time``, one
variable per channel with ``units`` and ``kind`` = ``"input"``, ``"output"`` or ``"drive"``
(the layout of :mod:`railrig.identification.recordings`), ready for
:func:`railrig.identification.spectral.estimate` and
:func:`railrig.identification.recordings.write_recording` (netCDF).  The same estimators read
measured recordings in the same layout.

Sampling model
--------------
The system is simulated exactly by :func:`railrig.analysis.timeresp.simulate_stream` with a
zero-order hold (Van Loan's matrix exponential, ``x[k+1] = Φ x[k] + Γ u[k]``) at the
simulation step ``1 / (sampling_rate_hz × oversampling)``, with the drive held over each
step.  With an anti-alias filter, every measured channel (inputs and outputs alike, as on a
real acquisition system with identical channels) passes a digital Butterworth low-pass filter
of the given order and cut-off at the simulation rate; the channels are then taken every
``oversampling``-th sample.  Drive channels (command signals generated digitally) are not
filtered.  Measurement noise (white, Gaussian, of the stated rms, one generator per channel
seeded as given) is added to the recorded samples.  With ``oversampling = 1`` and no filter the
recorded input and output sequences are related exactly by the discrete-time (ZOH) equivalent
of the model, :func:`railrig.analysis.timeresp.discrete_frequency_response`.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.signal
import xarray as xr

from ..analysis.timeresp import simulate_stream
from ..equations.statespace import StateSpace, as_system
from ..errors import AnalysisError, InputError, check_labels
from ..model import Model
from .testing import TestDescription

__all__ = ["record"]


def _measured_signals(system: StateSpace, desc: TestDescription
                      ) -> tuple[list[tuple[str, str, str, int]], list[int]]:
    """Channel table ``(channel, kind, source, index)`` with source 'input' or 'output'."""
    check_labels("excited input", desc.excited, system.inputs)
    check_labels("output", desc.outputs, system.outputs)
    table = []
    valid = list(system.inputs) + [o for o in system.outputs if o not in system.inputs]
    for name in desc.measured_inputs:
        if name in system.inputs:
            table.append((name, "input", "input", system.inputs.index(name)))
        elif name in system.outputs:
            table.append((name, "input", "output", system.outputs.index(name)))
        else:
            check_labels("measured input (model input or output)", [name], valid)
    for name in desc.outputs:
        table.append((name, "output", "output", system.outputs.index(name)))
    for name in desc.drive_channels:
        inp = name.split(":", 1)[1]
        table.append((name, "drive", "input", system.inputs.index(inp)))
    out_rows = sorted({idx for _, _, src, idx in table if src == "output"})
    return table, out_rows


def held_response(system: StateSpace, drive: np.ndarray, dt: float,
                   progress: bool = False) -> np.ndarray:
    """Outputs (n_steps, n_outputs) of ``system`` for a drive held over each step of ``dt`` s,
    exactly at the sample instants (:func:`railrig.analysis.timeresp.simulate_stream`, ZOH)."""
    d1 = system.D1
    if np.any(d1):
        bad = sorted({system.outputs[o] for o, _ in zip(*np.nonzero(d1), strict=True)})
        raise AnalysisError("output(s) " + ", ".join(bad) + " depend on the rate of an input "
                            "(D1 != 0); a held (sampled) drive has no rate at the sample "
                            "instants: measure other outputs or use the stepped-sine test")
    n_steps = drive.shape[0]
    inputs = {name: drive[:, j] for j, name in enumerate(system.inputs)}
    pieces: Any = simulate_stream(system, dt, n_steps, inputs, method="zoh")
    if progress:
        from tqdm import tqdm

        pieces = tqdm(pieces, desc="simulating", unit="chunk", mininterval=0.5, leave=False)
    y = np.empty((n_steps, len(system.outputs)))
    pos = 0
    for piece in pieces:
        size = piece.sizes["time"]
        for k, name in enumerate(system.outputs):
            y[pos:pos + size, k] = piece[name].values
        pos += size
    return y


def record(system: Model | StateSpace, desc: TestDescription, drive: np.ndarray, *,
           attrs: Mapping[str, Any] | None = None, progress: bool = False) -> xr.Dataset:
    """Simulate a test for given drive sequences and return the recording.

    Parameters
    ----------
    system : Model or StateSpace
    desc : TestDescription
    drive : ndarray, shape (n_steps, len(desc.excited))
        Drive of each excited input at the simulation step ``desc.simulation_step_s``
        (held), in the input's unit; ``n_steps`` a multiple of ``desc.oversampling``.
    attrs : mapping, optional
        Further dataset attributes.
    progress : bool
        Progress bar on the simulation.

    Returns
    -------
    xarray.Dataset
        The recording (layout of :mod:`railrig.identification.recordings`),
        ``n_steps / oversampling`` samples at ``desc.sampling_rate_hz``, time starting at 0 s.
    """
    from ..identification.recording_layout import recording_from_arrays

    system = as_system(system)
    table, out_rows = _measured_signals(system, desc)
    drive = np.asarray(drive, dtype=float)
    R = int(desc.oversampling)
    if drive.ndim != 2 or drive.shape[1] != len(desc.excited):
        raise InputError(f"drive must have shape (n_steps, {len(desc.excited)}), got "
                         f"{drive.shape}")
    if drive.shape[0] % R or drive.shape[0] < 2 * R:
        raise InputError(f"drive length {drive.shape[0]} must be a multiple of the "
                         f"oversampling {R} and give at least 2 samples")
    idx = check_labels("excited input", desc.excited, system.inputs)
    sub = StateSpace(system.A, system.B[:, idx], system.C[out_rows],
                     system.D[np.ix_(out_rows, idx)], system.states,
                     tuple(desc.excited), tuple(system.outputs[r] for r in out_rows),
                     system.D1[np.ix_(out_rows, idx)])
    dt = desc.simulation_step_s
    y = held_response(sub, drive, dt, progress) if out_rows else np.zeros((drive.shape[0], 0))
    full_u = np.zeros((drive.shape[0], len(system.inputs)))
    full_u[:, idx] = drive
    signals: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    kinds: dict[str, str] = {}
    for name, kind, src, k in table:
        if src == "input":
            sig = full_u[:, k]
            units[name] = system.input_units[k]
        else:
            sig = y[:, out_rows.index(k)]
            units[name] = system.output_units[k]
        if desc.anti_alias is not None and kind != "drive":
            sos = scipy.signal.butter(desc.anti_alias.order, desc.anti_alias.cutoff_hz,
                                      fs=1.0 / dt, output="sos")
            sig = scipy.signal.sosfilt(sos, sig)
        signals[name] = np.array(sig[::R], dtype=float)
        kinds[name] = kind
    for pos, name in enumerate(desc.channels):
        spec = desc.noise.get(name)
        if spec is None or spec.level == 0:
            continue
        clean = signals[name]
        sigma = spec.level * (float(np.sqrt(np.mean(clean**2))) if spec.relative else 1.0)
        seed = spec.seed if spec.seed is not None else [desc.seed, pos, 1729]
        signals[name] = clean + sigma * np.random.default_rng(seed).standard_normal(clean.size)
    n = drive.shape[0] // R
    time = np.arange(n) / desc.sampling_rate_hz
    meta = {"test_name": desc.name, "model": system.name,
            "simulation_step_s": dt, "oversampling": R,
            "anti_alias": json.dumps(desc.anti_alias.to_dict()) if desc.anti_alias else "none",
            "excited_inputs": ",".join(desc.excited),
            "test_description": json.dumps(desc.to_dict()),
            "source": "railrig simulated test"}
    meta.update(dict(attrs or {}))
    return recording_from_arrays(time, signals, units, kinds, attrs=meta)
