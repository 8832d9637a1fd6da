"""Diagnostic features of a stand test: band energies, transmissibilities, identified modes.

The stand replays the vertical track irregularity of a run at speed ``V``: each wheel's actuator
follows the rail under it, the rear wheelsets the same profile delayed by their distance behind
the first over ``V`` (:func:`railrig.analysis.stochastic.track_delays`).  Each rail is the common
vertical
profile plus or minus half the cross level, ``u_L,R = v ± c/2``; ``v`` has the FRA/AAR spectrum
(:mod:`railrig.vehicle.track`, class 5 vertical by default), ``c`` the same shape scaled by
``cross_level_ratio²``; the stand's band (high-pass and low-pass Butterworth magnitudes) limits
both.  Degraded actuators (``inputs.NAME.gain`` faults) scale their rows of the drive.

Features (each a float; names are stable strings)
-------------------------------------------------
``energy:CH:LO-HIHz``
    ``log10`` of the band energy ``∫ G_yy df`` of acceleration channel CH between LO and HI Hz,
    with G in (m/s²)²/Hz: log10 of (m/s²)².
``transmissibility:A>B:LO-HIHz``
    ``0.5·log10(E_B / E_A)``: log10 of the band-rms ratio from a channel A on one body to a
    channel B on an adjacent body (joined by an element), in the same direction.
``peak_frequency:CH:LO-HIHz`` (Hz), ``peak_damping:CH:LO-HIHz`` (ratio)
    The identified mode in that window: the spectrum's peak (parabolic interpolation of
    log G over three bins) and the half-power damping estimate ``(f₂ − f₁) / (2 f_peak)``
    (f₁, f₂: where G falls to half its peak, linear interpolation).

The same functions compute the features from any auto-spectra: from a recording (measured or
simulated; Welch, :func:`railrig.identification.welch.spectral_matrix`) with
:func:`features_from_recording`,
or exactly from the model with :func:`expected_features` — ``G_yy = H* G_uu Hᵀ`` plus the noise
floor — which is the *expectation* of what the stand test measures (without the random error of
a finite record).  A sensor gain error ``g`` (:func:`railrig.diagnosis.faults.sensor_gains`) scales
the channel's spectrum by ``g²``; sensor noise of ratio ``r`` adds white noise of variance
``r²·var(y)`` over ``[0, fs/2]`` to each channel (``fs`` = ``sampling_rate_hz`` of the feature set).
:func:`simulate_run` makes a full simulated stand test (time simulation) for checking that the
two routes agree within their statistical error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr

from ..errors import AnalysisError, InputError, check_labels
from ..model import Model, Output
from .faults import FaultedModel, OperatingCondition, Scenario, apply_scenario, sensor_gains
from .frftest import RandomDrive

TESTS = ("track", "random")  # the stand tests a feature set can describe

__all__ = [
    "StandDrive",
    "FeatureSet",
    "default_feature_set",
    "add_accelerometers",
    "corner_accelerometers",
    "drive_spectral_matrix",
    "expected_spectra",
    "features_from_spectra",
    "expected_features",
    "features_from_recording",
    "simulate_run",
    "FeatureAnalysis",
    "drive_inputs",
    "select_channels",
    "simulate_faulted_run",
    "RecordedFeatureAnalysis",
    "RandomDrive",
    "faulted_features",
    "feature_channel",
    "with_phase_reference",
]


@dataclass(frozen=True)
class StandDrive:
    """The stand's drive: the track of an imitated run.

    Parameters
    ----------
    track_class : int
        FRA/AAR class (5 or 6) of the vertical profile.
    cross_level_ratio : float
        rms of the cross level relative to the vertical profile (dimensionless).
    f_low_hz, f_high_hz : float
        Corner frequencies (Hz) of the stand's band: Butterworth high-pass (order 2, stroke
        limit) and low-pass (order 4, actuator bandwidth).
    """

    track_class: int = 5
    cross_level_ratio: float = 0.3
    f_low_hz: float = 0.4
    f_high_hz: float = 20.0


def drive_inputs(model: Model) -> list[tuple[str, tuple[float, float, float]]]:
    """The stand's driven inputs, ``(name, direction)``: the model's declared inputs, then the
    command input of every servo-hydraulic actuator (``actuators:`` section, direction of the
    actuator), in the order of the state-space inputs."""
    out = [(i.name, tuple(i.direction)) for i in model.inputs]
    for act in (model.extensions or {}).get("actuators", ()) or ():
        out.append((act.command, tuple(act.direction)))
    return out


def band_limit(f: np.ndarray, d: StandDrive) -> np.ndarray:
    """The power weight of the drive's band limits at frequencies ``f`` (Hz), dimensionless:
    ``r/(1 + r) · 1/(1 + (f/f_high)⁸)`` with ``r = (f/f_low)⁴`` (a fourth-order high-pass in
    power below ``d.f_low_hz``, an eighth-order low-pass above ``d.f_high_hz``)."""
    r_lo = (f / d.f_low_hz) ** 4
    return r_lo / (1 + r_lo) / (1 + (f / d.f_high_hz) ** 8)


def drive_spectral_matrix(model: Model, frequency: np.ndarray, speed_m_s: float,
                          drive: StandDrive = StandDrive(),
                          input_gains: Mapping[str, float] | None = None) -> np.ndarray:
    """Spectral matrix ``G_uu`` (m²/Hz, shape (m, m, F), ``G_ij = (2/T) E[U_i* U_j]``, real
    here) of the displacement inputs, before the wheelbase delays (which
    :func:`railrig.analysis.stochastic.output_psd` applies).

    Inputs named ``…L…``/``…R…`` at their end are the left/right rail (``u = v ± c/2``); any
    other input follows ``v``.
    """
    from ..vehicle.track import track_psd_temporal

    f = np.asarray(frequency, float)
    inputs = [name for name, _ in drive_inputs(model)]
    g = band_limit(f, drive) * track_psd_temporal(np.maximum(f, 1e-9), speed_m_s,
                                                   drive.track_class, "vertical")
    side = np.array([1.0 if n.endswith("L") else -1.0 if n.endswith("R") else 0.0
                     for n in inputs])
    S = g[None, None, :] * (1.0 + np.outer(side, side)[:, :, None]
                            * drive.cross_level_ratio ** 2 / 4.0)
    gains = np.array([float((input_gains or {}).get(n, 1.0)) for n in inputs])
    return (S * np.outer(gains, gains)[:, :, None]).astype(complex)


@dataclass(frozen=True)
class FeatureSet:
    """Which features to compute (see the module docstring).

    Parameters
    ----------
    channels : tuple of str
        Acceleration outputs (m/s²) used.
    bands : tuple of (float, float)
        Frequency bands, Hz (of the band energies, or of the FRF band means).
    pairs : tuple of (str, str)
        (A, B) channel pairs for transmissibilities.
    peaks : tuple of (str, float, float)
        (channel, LO, HI) windows for mode identification, Hz.
    sampling_rate_hz : float
        Sampling rate of the (real or simulated) test; sets the noise floor and Nyquist.
    frequency_step_hz : float
        Grid step of the exact route, Hz.
    drive : StandDrive
        The track replay (``test="track"``).
    extra_outputs : tuple of Output
        Accelerometers the feature set adds to the model (:meth:`instrument`).
    test : {"track", "random"}
        The stand test: ``"track"`` replays the track (auto-spectrum features above),
        ``"random"`` is the diagnostic random test with FRF features
        (:mod:`railrig.diagnosis.frftest`).
    drives : tuple of str
        Random test: the recorded drives (the stand's driven inputs, :func:`drive_inputs`).
    random_drive : RandomDrive
        Random test: level, band and shaping filter of each drive.
    segment_s : float
        Random test: Welch segment length, s (bin spacing ``1/segment_s``).
    oversample : int
        Random test: simulation rate over the sampling rate (sets the FOH factor).
    phase_reference : tuple of float
        Random test: the nominal model's phase of every (channel, drive, band), rad; phases
        are taken within ±π of it.
    error_floor : tuple of float
        Random test: per feature, the standard deviation of the recorded-minus-exact error
        that the coherence model does not explain (window leakage of the long-memory modes),
        measured on healthy simulated tests by :func:`railrig.diagnosis.dataset.channel_check`;
        empty when not measured.
    """

    channels: tuple[str, ...]
    bands: tuple[tuple[float, float], ...] = ((0.5, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 16.0))
    pairs: tuple[tuple[str, str], ...] = ()
    peaks: tuple[tuple[str, float, float], ...] = ()
    sampling_rate_hz: float = 200.0
    frequency_step_hz: float = 0.05
    drive: StandDrive = field(default_factory=StandDrive)
    extra_outputs: tuple[Output, ...] = ()
    test: str = "track"
    drives: tuple[str, ...] = ()
    random_drive: RandomDrive = field(default_factory=RandomDrive)
    segment_s: float = 10.0
    oversample: int = 4
    phase_reference: tuple[float, ...] = ()
    error_floor: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.test not in TESTS:
            raise InputError(f"feature set: test must be one of {', '.join(TESTS)}, got "
                             f"{self.test!r}")
        if self.test == "random" and not self.drives:
            raise InputError("feature set of the random test: name the recorded drives "
                             "(drives=...)")

    @property
    def names(self) -> list[str]:
        """Feature names, in the order of every feature vector."""
        if self.test == "random":
            from .frftest import frf_feature_names

            return frf_feature_names(self)
        out = [f"energy:{c}:{_band(b)}" for c in self.channels for b in self.bands]
        out += [f"transmissibility:{a}>{b}:{_band(bd)}" for a, b in self.pairs
                for bd in self.bands]
        for c, lo, hi in self.peaks:
            out += [f"peak_frequency:{c}:{_band((lo, hi))}", f"peak_damping:{c}:{_band((lo, hi))}"]
        return out

    @property
    def f_max_hz(self) -> float:
        hi = max([b[1] for b in self.bands] + [p[2] for p in self.peaks])
        return float(min(hi * 1.25, self.sampling_rate_hz / 2))

    def to_dict(self) -> dict[str, Any]:
        return {"channels": list(self.channels), "bands": [list(b) for b in self.bands],
                "pairs": [list(p) for p in self.pairs], "peaks": [list(p) for p in self.peaks],
                "sampling_rate_hz": self.sampling_rate_hz,
                "frequency_step_hz": self.frequency_step_hz,
                "drive": dict(vars(self.drive)),
                "extra_outputs": [dict(vars(o)) for o in self.extra_outputs],
                "test": self.test, "drives": list(self.drives),
                "random_drive": dict(vars(self.random_drive)), "segment_s": self.segment_s,
                "oversample": self.oversample,
                "phase_reference": [float(v) for v in self.phase_reference],
                "error_floor": [float(v) for v in self.error_floor],
                "names": self.names}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> FeatureSet:
        return cls(channels=tuple(d["channels"]), bands=tuple(tuple(b) for b in d["bands"]),
                   pairs=tuple(tuple(p) for p in d["pairs"]),
                   peaks=tuple((p[0], float(p[1]), float(p[2])) for p in d["peaks"]),
                   sampling_rate_hz=float(d["sampling_rate_hz"]),
                   frequency_step_hz=float(d["frequency_step_hz"]),
                   drive=StandDrive(**d["drive"]),
                   extra_outputs=tuple(
                       Output(**{k: tuple(v) if isinstance(v, list) else v
                                 for k, v in o.items()}) for o in d.get("extra_outputs", [])),
                   test=str(d.get("test", "track")), drives=tuple(d.get("drives", ())),
                   random_drive=RandomDrive(**d.get("random_drive", {})),
                   segment_s=float(d.get("segment_s", 10.0)),
                   oversample=int(d.get("oversample", 4)),
                   phase_reference=tuple(float(v) for v in d.get("phase_reference", ())),
                   error_floor=tuple(float(v) for v in d.get("error_floor", ())))

    def instrument(self, model: Model) -> Model:
        """``model`` with the feature set's extra accelerometers added (those it lacks)."""
        have = {o.name for o in model.outputs}
        missing = [o for o in self.extra_outputs if o.name not in have]
        return add_accelerometers(model, missing) if missing else model


def _band(b: Sequence[float]) -> str:
    return f"{b[0]:g}-{b[1]:g}Hz"


def add_accelerometers(model: Model, outputs: Sequence[Output]) -> Model:
    """``model`` with more acceleration outputs (sensors); names must be new."""
    import dataclasses

    from ..model.modelfile import check_model

    taken = {o.name for o in model.outputs}
    dup = [o.name for o in outputs if o.name in taken]
    if dup:
        raise InputError(f"outputs {', '.join(map(repr, dup))} already exist in model "
                         f"'{model.name}'")
    out = dataclasses.replace(model, outputs=tuple(model.outputs) + tuple(outputs))
    check_model(out)
    return out


def corner_accelerometers(model: Model, bodies: Sequence[str], half_width: float = 1.0
                          ) -> tuple[Output, ...]:
    """Vertical accelerometers at ``y = ±half_width`` (m); they see roll as well as bounce.

    A body that rests on other listed bodies (joined by an element, lower centre of gravity)
    gets a pair above each of them, ``a_BODY_over_LOWER_L_z`` / ``…_R_z`` at the lower body's
    ``x`` (so that each suspension has a sensor on both ends); any other body gets
    ``a_BODY_L_z`` / ``a_BODY_R_z`` beside its centre of gravity.
    """
    out = []
    for name in bodies:
        b = model.body(name)
        x, _, z = b.position
        below = [o for o in bodies if o != name and _adjacent(model, name, o)
                 and model.body(o).position[2] < z]
        spots = ([(f"{name}_over_{o}", model.body(o).position[0]) for o in below]
                 if below else [(name, x)])
        for tag, xs in spots:
            for side, s in (("L", 1.0), ("R", -1.0)):
                out.append(Output(name=f"a_{tag}_{side}_z", type="acceleration", body=name,
                                  point=(xs, s * half_width, z), direction=(0.0, 0.0, 1.0)))
    return tuple(out)


def _adjacent(model: Model, a: str, b: str) -> bool:
    for e in model.elements:
        if {e.body_i, e.body_j} == {a, b}:
            return True
    return False


def default_feature_set(model: Model, *, extra_bodies: Sequence[str] | None = None,
                        drive: StandDrive = StandDrive(), test: str = "track",
                        **kw: Any) -> FeatureSet:
    """A feature set for a vehicle on a stand.

    With ``test="random"`` (the diagnostic random test, :mod:`railrig.diagnosis.frftest`) the
    same channels give FRF features from every driven input (no pairs, no peak windows), and
    the phase reference is the nominal model's.

    Adds corner accelerometers on ``extra_bodies`` (default: every body that is not a wheelset),
    uses every acceleration output along an actuator's direction (vertical ones on a vertical
    stand) that the drive excites,
    pairs channels on adjacent bodies with the same direction (lower body first) and identifies
    one mode per carbody channel in 0.5–3 Hz and per other channel in 5–12 Hz.
    """
    if extra_bodies is None:
        extra_bodies = [b.name for b in model.bodies if not b.name.startswith("wheelset")]
    extra = corner_accelerometers(model, extra_bodies) if extra_bodies else ()
    inst = add_accelerometers(model, extra) if extra else model
    dirs = [d for _, d in drive_inputs(inst)]
    acc = [o for o in inst.outputs if o.type == "acceleration"
           and any(abs(float(np.dot(o.direction, d))) > 0.99 for d in dirs)]
    probe = FeatureSet(channels=tuple(o.name for o in acc), drive=drive, **kw)
    g = expected_spectra(FaultedModel(inst, Scenario()), probe)
    level = g.integrate("frequency").values
    keep = [o for o, e in zip(acc, level, strict=True) if e > 1e-12 * level.max()]
    pairs = []
    for oa in keep:
        for ob in keep:
            za = inst.body(oa.body).position[2]
            zb = inst.body(ob.body).position[2]
            if (oa.body != ob.body and za < zb and tuple(oa.direction) == tuple(ob.direction)
                    and _adjacent(inst, oa.body, ob.body)
                    and abs(oa.point[1] - ob.point[1]) < 1e-9
                    and abs(oa.point[0] - ob.point[0]) < 2.0):
                pairs.append((oa.name, ob.name))
    peaks = [(o.name, 0.5, 3.0) if o.body == "carbody" else (o.name, 5.0, 12.0) for o in keep]
    if test == "random":
        fs = FeatureSet(channels=tuple(o.name for o in keep), drive=drive, extra_outputs=extra,
                        test="random", drives=tuple(n for n, _ in drive_inputs(inst)), **kw)
        return with_phase_reference(fs, model)
    if test != "track":
        raise InputError(f"test must be one of {', '.join(TESTS)}, got {test!r}")
    return FeatureSet(channels=tuple(o.name for o in keep), pairs=tuple(pairs),
                      peaks=tuple(peaks), drive=drive, extra_outputs=extra, **kw)


def with_phase_reference(fs: FeatureSet, model: Model) -> FeatureSet:
    """A random-test feature set with the phase reference of ``model`` (nominal, no noise)."""
    import dataclasses

    from .frftest import expected_random_features

    free = dataclasses.replace(fs, phase_reference=())
    x = expected_random_features(apply_scenario(fs.instrument(model), Scenario()), free).values
    return dataclasses.replace(fs, phase_reference=tuple(float(v) for v in x[1::2]))


def _grid(fs: FeatureSet) -> np.ndarray:
    lo = min([b[0] for b in fs.bands] + [p[1] for p in fs.peaks])
    start = max(fs.frequency_step_hz, lo - 2 * fs.frequency_step_hz)
    return np.arange(start, fs.f_max_hz + fs.frequency_step_hz / 2, fs.frequency_step_hz)


def expected_spectra(fm: FaultedModel, fs: FeatureSet, frequency: np.ndarray | None = None
                     ) -> xr.DataArray:
    """Exact auto-spectra ``G_yy`` ((m/s²)²/Hz) of the feature set's channels, noise included.

    Returns
    -------
    xarray.DataArray
        dims ``("channel", "frequency")``.
    """
    from ..analysis.stochastic import output_psd, track_delays

    model = fs.instrument(fm.model)
    f = _grid(fs) if frequency is None else np.asarray(frequency, float)
    speed = fm.scenario.condition.speed_m_s
    S = drive_spectral_matrix(model, f, speed, fs.drive, fm.input_gains)
    resp = output_psd(model, S, f, delays=track_delays(model, speed), outputs=list(fs.channels),
                      method="direct")  # one solve per frequency: faster than Schur here
    g = np.real(np.einsum("iif->if", resp.data.values))
    g = np.maximum(g, 0.0)
    cond = fm.scenario.condition
    gains = sensor_gains(fs.channels, cond.gain_error, cond.seed) ** 2
    g = g * gains[:, None]
    noise = cond.noise
    if noise:
        # the channel's variance up to Nyquist: the grid, plus a coarse log-spaced tail above it
        var = _trapz(g, f)
        nyquist = fs.sampling_rate_hz / 2
        if f[-1] < nyquist:
            ft = np.geomspace(f[-1], nyquist, 60)
            St = drive_spectral_matrix(model, ft, speed, fs.drive, fm.input_gains)
            tail = output_psd(model, St, ft, delays=track_delays(model, speed),
                              outputs=list(fs.channels), method="direct")
            var = var + gains * _trapz(np.real(np.einsum("iif->if", tail.data.values)), ft)
        g = g + (noise ** 2 * var / nyquist)[:, None]
    da = xr.DataArray(g, dims=("channel", "frequency"),
                      coords={"channel": list(fs.channels), "frequency": f},
                      attrs={"units": "(m/s2)^2/Hz"})
    da.coords["frequency"].attrs["units"] = "Hz"
    return da


def _trapz(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    return np.sum((y[..., 1:] + y[..., :-1]) * np.diff(x) / 2, axis=-1)


def _band_energy(g: np.ndarray, f: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """∫_lo^hi g df by the trapezoidal rule on the grid, with linear interpolation at the ends."""
    inner = (f > lo) & (f < hi)
    x = np.concatenate([[lo], f[inner], [hi]])
    y = np.concatenate([np.interp(lo, f, g)[None] if g.ndim == 1 else
                        np.array([np.interp(lo, f, r) for r in g])[:, None],
                        g[..., inner],
                        np.interp(hi, f, g)[None] if g.ndim == 1 else
                        np.array([np.interp(hi, f, r) for r in g])[:, None]], axis=-1)
    return _trapz(y, x)


def _peak(g: np.ndarray, f: np.ndarray, lo: float, hi: float) -> tuple[float, float]:
    sel = np.flatnonzero((f >= lo) & (f <= hi))
    if sel.size < 3:
        raise AnalysisError(f"peak window {lo}-{hi} Hz holds fewer than 3 frequency bins")
    gg, ff = g[sel], f[sel]
    i = int(np.argmax(gg))
    fp = ff[i]
    if 0 < i < len(gg) - 1 and np.all(gg[i - 1:i + 2] > 0):
        y0, y1, y2 = np.log(gg[i - 1:i + 2])
        den = y0 - 2 * y1 + y2
        if den < 0:
            fp = ff[i] + 0.5 * (y0 - y2) / den * (ff[1] - ff[0])
    half = gg[i] / 2
    j = i
    while j > 0 and gg[j] > half:
        j -= 1
    f1 = ff[j] if gg[j] > half else np.interp(half, [gg[j], gg[j + 1]], [ff[j], ff[j + 1]])
    k = i
    while k < len(gg) - 1 and gg[k] > half:
        k += 1
    f2 = ff[k] if gg[k] > half else np.interp(half, [gg[k], gg[k - 1]], [ff[k], ff[k - 1]])
    return float(fp), float((f2 - f1) / (2 * fp))


def features_from_spectra(spectra: xr.DataArray, fs: FeatureSet) -> xr.DataArray:
    """The features (see the module docstring) from auto-spectra ``(channel, frequency)``.

    Returns
    -------
    xarray.DataArray
        dims ``("feature",)``, coordinate ``feature`` = :attr:`FeatureSet.names`.
    """
    check_labels("channel", list(fs.channels), [str(c) for c in spectra["channel"].values])
    f = np.asarray(spectra["frequency"].values, float)
    g = {c: np.asarray(spectra.sel(channel=c).values, float) for c in fs.channels}
    energy = {(c, b): float(_band_energy(g[c], f, *b)) for c in fs.channels for b in fs.bands}
    values: list[float] = []
    for c in fs.channels:
        for b in fs.bands:
            values.append(math.log10(max(energy[(c, b)], 1e-300)))
    for a, bb in fs.pairs:
        for b in fs.bands:
            values.append(0.5 * math.log10(max(energy[(bb, b)], 1e-300)
                                           / max(energy[(a, b)], 1e-300)))
    for c, lo, hi in fs.peaks:
        values += list(_peak(g[c], f, lo, hi))
    units = ["log10((m/s2)^2)"] * (len(fs.channels) * len(fs.bands))
    units += ["log10(1)"] * (len(fs.pairs) * len(fs.bands)) + ["Hz", "1"] * len(fs.peaks)
    return xr.DataArray(np.array(values), dims=("feature",),
                        coords={"feature": fs.names, "units": ("feature", units)},
                        attrs={"units": "per feature (see coordinate 'units')"})


def expected_features(model: Model, scenario: Scenario, fs: FeatureSet) -> xr.DataArray:
    """Features expected from a stand test of ``model`` under ``scenario`` (exact spectra, or
    for the random test the exact FRF)."""
    fm = apply_scenario(fs.instrument(model), scenario)
    return faulted_features(fm, fs)


def faulted_features(fm: FaultedModel, fs: FeatureSet, duration_s: float = math.inf
                     ) -> xr.DataArray:
    """:func:`expected_features` of a model with its scenario applied; for the random test
    with the coordinate ``sd``, the modelled random error of a ``duration_s``-second test."""
    if fs.test == "random":
        from .frftest import expected_random_features

        return expected_random_features(fm, fs, duration_s)
    return features_from_spectra(expected_spectra(fm, fs), fs)


def features_from_recording(recording: xr.Dataset, fs: FeatureSet, *, nperseg: int | None = None
                            ) -> xr.DataArray:
    """Features from a recording (measured or simulated) in the layout of
    :mod:`railrig.identification.welch`: Welch auto-spectra (Hann, 50 % overlap, ``nperseg``
    samples,
    default ``10 s`` of data), then :func:`features_from_spectra`."""
    from ..identification.welch import spectral_matrix

    if fs.test == "random":
        from .frftest import random_features_from_recording

        return random_features_from_recording(recording, fs, nperseg=nperseg)
    rate = float(recording.attrs.get("sampling_rate_hz", fs.sampling_rate_hz))
    n = int(nperseg or round(10.0 * rate))
    check_labels("channel", list(fs.channels), list(recording.data_vars))
    sm = spectral_matrix(recording, list(fs.channels), nperseg=n)
    auto = np.real(np.einsum("iif->if", sm.values))
    da = xr.DataArray(auto, dims=("channel", "frequency"),
                      coords={"channel": list(fs.channels),
                              "frequency": np.asarray(sm["frequency"].values, float)})
    return features_from_spectra(da.isel(frequency=slice(1, None)), fs)


def simulate_run(model: Model, scenario: Scenario, fs: FeatureSet, *, duration_s: float = 300.0,
                 seed: int = 0, oversample: int = 4) -> xr.Dataset:
    """A full simulated stand test: drive synthesised from ``G_uu`` with the wheelbase delays,
    time simulation (:func:`railrig.analysis.timeresp.simulate`, FOH) at ``oversample`` times the
    feature set's sampling rate (the stiff wheel contacts ring at hundreds of Hz), anti-alias
    filtering and decimation to the sampling rate, sensor noise added.

    Returns
    -------
    xarray.Dataset
        A recording (:mod:`railrig.identification.recordings` layout) of the feature set's channels
        (m/s²).
    """
    fm = apply_scenario(fs.instrument(model), scenario)
    return simulate_faulted_run(fm, fs, duration_s=duration_s, seed=seed, oversample=oversample)


def simulate_faulted_run(fm: FaultedModel, fs: FeatureSet, *, duration_s: float = 300.0,
                         seed: int = 0, oversample: int = 4) -> xr.Dataset:
    """:func:`simulate_run` of a model with its scenario already applied (``fm.model`` must
    carry the feature set's accelerometers: :meth:`FeatureSet.instrument`)."""
    import scipy.signal

    from ..analysis.stochastic import track_delays
    from ..analysis.timeresp import simulate
    from ..identification.recording_layout import recording_from_arrays

    if fs.test == "random":
        from .frftest import simulate_random_run

        return simulate_random_run(fm, fs, duration_s=duration_s, seed=seed)
    scenario = fm.scenario
    out_rate = fs.sampling_rate_hz
    rate = out_rate * int(oversample)
    n = int(round(duration_s * out_rate)) * int(oversample)
    rng = np.random.default_rng([int(seed), 3])
    f = np.fft.rfftfreq(n, 1 / rate)
    inputs = [name for name, _ in drive_inputs(fm.model)]
    S = drive_spectral_matrix(fm.model, np.maximum(f, 1e-9), scenario.condition.speed_m_s,
                              fs.drive, fm.input_gains)
    S[:, :, 0] = 0.0
    tau = track_delays(fm.model, scenario.condition.speed_m_s, inputs)
    ph = np.exp(-2j * np.pi * f[None, :] * np.array([tau[i] for i in inputs])[:, None])
    # U_k = sqrt(n·rate/2)·L ξ with L Lᴴ = S(f_k) (the one-sided PSD ↔ DFT scaling), ξ ~ CN(0, 1)
    w, V = np.linalg.eigh(np.moveaxis(S.real, -1, 0))
    L = V * np.sqrt(np.maximum(w, 0.0))[:, None, :]
    xi = (rng.standard_normal((len(f), len(inputs))) + 1j * rng.standard_normal(
        (len(f), len(inputs)))) / np.sqrt(2)
    U = np.einsum("fij,fj->if", L, xi) * np.sqrt(n * rate / 2) * ph
    u = np.fft.irfft(U, n=n, axis=-1)
    t = np.arange(n) / rate
    resp = simulate(fm.model, t, {name: u[i] for i, name in enumerate(inputs)},
                    outputs=list(fs.channels))
    channels = {}
    # anti-alias filter of the acquisition: Butterworth (order 8) at 0.4 × the output rate,
    # applied forwards and backwards (no phase), then every ``oversample``-th sample is kept
    sos = scipy.signal.butter(8, 0.4 * out_rate, fs=rate, output="sos")
    cond = scenario.condition
    gains = sensor_gains(fs.channels, cond.gain_error, cond.seed)
    for c, gain in zip(fs.channels, gains, strict=True):
        y = np.asarray(resp.data[c].values if hasattr(resp, "data") else resp[c].values)
        y = gain * scipy.signal.sosfiltfilt(sos, y)[:: int(oversample)]
        if scenario.condition.noise:
            y = y + rng.standard_normal(y.size) * scenario.condition.noise * np.std(y)
        channels[c] = y
    t = t[:: int(oversample)]
    return recording_from_arrays(t, channels, units={c: "m/s2" for c in fs.channels},
                                 kinds={c: "output" for c in fs.channels},
                                 attrs={"scenario": scenario.label, "seed": int(seed)})


@dataclass(frozen=True)
class FeatureAnalysis:
    """Sweep analysis: the expected features of a :class:`~railrig.diagnosis.faults.FaultedModel`
    (use with ``builder=railrig.diagnosis.faults.build_case``)."""

    feature_set: FeatureSet
    duration_s: float = math.inf

    def __call__(self, fm: FaultedModel) -> dict[str, float]:
        feats = faulted_features(fm, self.feature_set, self.duration_s)
        out = {str(k): float(v) for k, v in zip(feats["feature"].values, feats.values,
                                                strict=True)}
        if "sd" in feats.coords:  # the random test's per-case error model
            out.update({f"sd:{k}": float(v) for k, v in zip(feats["feature"].values,
                                                             feats["sd"].values, strict=True)})
        return out


def case_seed(scenario: Scenario, seed: int) -> int:
    """A seed for the simulated test of one case: a hash (CRC-32) of the case's values and
    ``seed``, so that every case of a dataset has its own drive and noise, reproducibly."""
    import json
    import zlib

    text = json.dumps(scenario.to_values(), sort_keys=True) + f"/{int(seed)}"
    return zlib.crc32(text.encode())


@dataclass(frozen=True)
class RecordedFeatureAnalysis:
    """Sweep analysis: the features of a full simulated stand test of a
    :class:`~railrig.diagnosis.faults.FaultedModel` (:func:`simulate_faulted_run` of ``duration_s``
    seconds, then :func:`features_from_recording`) — the same processing as at diagnosis
    time.  Each case's drive and noise are seeded by :func:`case_seed`."""

    feature_set: FeatureSet
    duration_s: float = 300.0
    seed: int = 0
    nperseg: int | None = None

    def __call__(self, fm: FaultedModel) -> dict[str, float]:
        rec = simulate_faulted_run(fm, self.feature_set, duration_s=self.duration_s,
                                   seed=case_seed(fm.scenario, self.seed))
        feats = features_from_recording(rec, self.feature_set, nperseg=self.nperseg)
        return {str(k): float(v) for k, v in zip(feats["feature"].values, feats.values,
                                                 strict=True)}


def select_channels(fs: FeatureSet, *, include: str | None = None,
                    exclude: Sequence[str] = ()) -> FeatureSet:
    """The feature set restricted to channels matching the regular expression ``include``
    (all when ``None``) and matching none of ``exclude`` (channel names or regular
    expressions); transmissibility pairs and peak windows of a dropped channel are dropped.

    Raises
    ------
    InputError
        If no channel is left.
    """
    import dataclasses
    import re

    def keep(c: str) -> bool:
        if include is not None and not re.search(include, c):
            return False
        return not any(c == x or re.search(x, c) for x in exclude)

    chans = tuple(c for c in fs.channels if keep(c))
    if not chans:
        raise InputError(f"no channel left of {', '.join(fs.channels)} (include {include!r}, "
                         f"exclude {list(exclude)!r})")
    def blocks(values: tuple[float, ...], per: int) -> tuple[float, ...]:
        return tuple(v for k, c in enumerate(fs.channels) if keep(c)
                     for v in values[k * per:(k + 1) * per])

    per = len(fs.drives) * len(fs.bands)
    return dataclasses.replace(
        fs, channels=chans, pairs=tuple(p for p in fs.pairs if keep(p[0]) and keep(p[1])),
        peaks=tuple(p for p in fs.peaks if keep(p[0])),
        phase_reference=blocks(fs.phase_reference, per),
        error_floor=blocks(fs.error_floor, 2 * per))


def feature_channel(name: str) -> str:
    """The acceleration channel a feature is computed from (the output B of a
    transmissibility ``A>B``, the output of an FRF ``CH/IN``)."""
    what = name.split(":")[1]
    return what.split(">")[-1].split("/")[0]


def nominal_condition() -> OperatingCondition:
    """The nominal operating condition (empty, 30 m/s, no noise, no scatter)."""
    return OperatingCondition()
