"""Parameter sweeps on Dask distributed, streamed to Parquet and resumable.

A sweep runs one analysis ``f(model) -> {name: scalar or array}`` on many variants of a model:
a full factorial grid, random samples (Monte Carlo or a Latin hypercube, seeded), or an explicit
list of parameter sets or of models.  Cases are cut into chunks; each chunk is one Dask task
(enough work per task to amortise the scheduling cost, a few milliseconds per task).  As each
chunk finishes its rows are written to ``STORE/chunk-NNNNN.parquet`` (atomically), so a sweep
that is interrupted (killed, out of time, a lost cluster) is resumed by running it again with
the same arguments: the finished chunks are read back and only the missing ones are computed.
``STORE/manifest.json`` describes the sweep (model, cases, analysis, chunking) and a
fingerprint; a store is never mixed with a different sweep.

Where the analysis fails on a single case (a singular matrix, a model check that rejects a
sampled value), the row is kept with ``status = "failed"`` and the error message, and the
sweep goes on.

Schedulers
----------
``scheduler=None`` (default)
    An in-process :class:`distributed.LocalCluster` with ``n_workers`` worker processes, one
    thread each (numerical work holds the GIL in part; processes scale).
``scheduler="tcp://HOST:PORT"``
    An existing Dask cluster (``dask scheduler`` / ``dask worker``); railrig must be importable
    on the workers.
``scheduler="serial"``
    No Dask at all: the chunks run one after the other in this process (the reference).
a :class:`distributed.Client`
    Use it as it is.

Table layout
------------
One row per case: ``case`` (int, 0-based), ``chunk`` (int), one column per swept parameter
``param:PATH`` (the value set, or the factor applied with ``mode="factor"``), ``status``
(``"ok"`` or ``"failed"``), ``error`` (``""`` or ``"TypeName: message"``), then the analysis
results: a scalar becomes a float column; an array a list column (flattened in C order); a
complex value is split into ``NAME.real`` and ``NAME.imag``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from ..errors import AnalysisError, InputError
from ..io import atomic_path, atomic_write_text
from ..model import Model
from ..model.paths import scale_parameter

__all__ = [
    "Case",
    "grid",
    "monte_carlo",
    "latin_hypercube",
    "variants",
    "batched",
    "ModalSummary",
    "modal_summary",
    "modal_frequencies",
    "run_sweep",
    "read_sweep",
    "SweepResult",
]

STORE_FORMAT = "railrig-sweep/1"


# --------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class Case:
    """One case of a sweep.

    Parameters
    ----------
    index : int
        0-based position in the sweep.
    values : tuple of (str, float)
        Parameter paths and their values (``mode="value"``) or factors (``mode="factor"``).
    model : Model, optional
        A complete model variant; when given, ``values`` only label the row.
    """

    index: int
    values: tuple[tuple[str, float], ...] = ()
    model: Model | None = None


def grid(axes: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    """The full factorial grid of the given parameter values.

    Parameters
    ----------
    axes : mapping of str to sequence of float
        Parameter path → the values it takes (or the factors, with ``mode="factor"``).

    Returns
    -------
    list of dict
        ``prod(len(v))`` parameter sets, the last path varying fastest.
    """
    if not axes:
        raise InputError("grid: give at least one parameter path with its values")
    paths = list(axes)
    for p in paths:
        if len(axes[p]) == 0:
            raise InputError(f"grid: parameter '{p}' has no values")
    return [dict(zip(paths, map(float, combo), strict=True))
            for combo in itertools.product(*(axes[p] for p in paths))]


def _check_bounds(bounds: Mapping[str, tuple[float, float]], what: str) -> list[str]:
    if not bounds:
        raise InputError(f"{what}: give at least one parameter path with (low, high)")
    for p, b in bounds.items():
        if len(b) != 2 or not float(b[0]) < float(b[1]):
            raise InputError(f"{what}: parameter '{p}': expected (low, high) with low < high, "
                             f"got {tuple(b)}")
    return list(bounds)


def monte_carlo(bounds: Mapping[str, tuple[float, float]], n: int, *,
                seed: int = 0, log: bool = False) -> list[dict[str, float]]:
    """Independent uniform random samples in a box.

    Parameters
    ----------
    bounds : mapping of str to (float, float)
        Parameter path → (low, high), in the parameter's unit (or as factors).
    n : int
        Number of samples.
    seed : int
        Seed of the :class:`numpy.random.Generator` (same seed, same samples).
    log : bool
        Uniform in the logarithm (for quantities spanning decades); bounds must be > 0.
    """
    paths = _check_bounds(bounds, "monte_carlo")
    u = np.random.default_rng(seed).random((int(n), len(paths)))
    return _scale_unit(u, bounds, paths, log)


def latin_hypercube(bounds: Mapping[str, tuple[float, float]], n: int, *,
                    seed: int = 0, log: bool = False) -> list[dict[str, float]]:
    """A Latin hypercube sample (``scipy.stats.qmc.LatinHypercube``, seeded) in a box.

    Each parameter's range is cut into ``n`` equal strata and each stratum holds exactly one
    sample.  Arguments as :func:`monte_carlo`.
    """
    from scipy.stats import qmc

    paths = _check_bounds(bounds, "latin_hypercube")
    u = qmc.LatinHypercube(d=len(paths), seed=np.random.default_rng(seed)).random(int(n))
    return _scale_unit(u, bounds, paths, log)


def _scale_unit(u: np.ndarray, bounds, paths: list[str], log: bool) -> list[dict[str, float]]:
    lo = np.array([float(bounds[p][0]) for p in paths])
    hi = np.array([float(bounds[p][1]) for p in paths])
    if log:
        if np.any(lo <= 0):
            raise InputError("log sampling needs bounds > 0")
        x = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo)))
    else:
        x = lo + u * (hi - lo)
    return [dict(zip(paths, map(float, row), strict=True)) for row in x]


def variants(models: Iterable[Model]) -> list[Model]:
    """A list of model variants to sweep over (for clarity at the call site)."""
    out = list(models)
    for m in out:
        if not isinstance(m, Model):
            raise InputError(f"variants: expected Model objects, got {type(m).__name__}")
    return out


# --------------------------------------------------------------------------- analyses
def batched(fn: Callable[[Sequence[Model]], list[dict[str, Any]]]):
    """Mark ``fn(models) -> list of result dicts`` as a batched analysis.

    The sweep then calls it once per chunk with all the chunk's models, so that it can stack
    many small problems into one numpy call.  If the batch raises, each model is retried
    alone so that only the failing cases are marked failed.
    """
    fn.batched = True  # type: ignore[attr-defined]
    return fn


@dataclass(frozen=True)
class ModalSummary:
    """Batched analysis: the lowest ``n_modes`` oscillatory modes of each model.

    The state matrices of a whole chunk are stacked into a ``(k, n, n)`` array and their
    eigenvalues and eigenvectors found by one ``numpy.linalg.eig`` call (the eigenvectors give
    each eigenvalue's condition for the zero test of :mod:`railrig.equations.spectrum`).
    Eigenvalues
    with
    ``Im λ > 0`` are the oscillatory modes; ``f_n = |λ| / 2π`` (Hz), ``ζ = −Re λ / |λ|``.

    Results per case: ``frequency_hz`` (n_modes,), ``damping_ratio`` (n_modes,), both in
    increasing natural frequency (NaN-padded when a model has fewer modes), ``min_damping_ratio``
    (over all oscillatory modes), ``max_real_part`` (1/s: the largest real part of the eigenvalues
    that are not zero; the zero eigenvalues of rigid-body modes, computed as ``±√(eps ‖A‖)`` and
    so with a real part of either sign, are left out), ``n_zero`` (the number of zero
    eigenvalues) and ``stable`` (1 when every eigenvalue that is not zero has ``Re λ < −τ``, 0
    otherwise), all by the one definition of :mod:`railrig.equations.spectrum`.
    """

    n_modes: int = 12
    speed: float | None = None
    batched: bool = True

    def __call__(self, models: Sequence[Model]) -> list[dict[str, Any]]:
        from ..equations.statespace import state_space

        systems = [state_space(m, speed=self.speed) for m in models]
        mats = [s.A for s in systems]
        shapes = {a.shape for a in mats}
        if len(shapes) == 1:
            lam, right = np.linalg.eig(np.stack(mats))
            eig = list(zip(lam, right, strict=True))
        else:  # variants of different size: no stacking
            eig = [np.linalg.eig(a) for a in mats]
        return [self._summary(s, lam, right) for s, (lam, right) in
                zip(systems, eig, strict=True)]

    def _summary(self, system, lam: np.ndarray, right: np.ndarray) -> dict[str, Any]:
        from ..equations.spectrum import spectrum

        # one of each conjugate pair; zero (rigid-body) eigenvalues dropped by the one rule of
        # railrig.equations.spectrum (the left eigenvectors are the rows of V⁻¹, normalised yᴴx = 1)
        try:
            left = np.conj(np.linalg.inv(right)).T
        except np.linalg.LinAlgError:  # an exactly defective eigenvalue: parallel eigenvectors
            left = np.conj(np.linalg.pinv(right)).T
        spec = spectrum(system, (lam, left, right))
        osc = lam[(lam.imag > spec.tolerance) & ~spec.zero]
        wn = np.abs(osc)
        order = np.argsort(wn, kind="stable")
        wn, osc = wn[order], osc[order]
        zeta = -osc.real / wn
        freq = np.full(self.n_modes, np.nan)
        damp = np.full(self.n_modes, np.nan)
        k = min(self.n_modes, osc.size)
        freq[:k] = wn[:k] / (2 * np.pi)
        damp[:k] = zeta[:k]
        return {"frequency_hz": freq, "damping_ratio": damp,
                "min_damping_ratio": float(np.min(zeta)) if zeta.size else float("nan"),
                "max_real_part": float(np.max(lam.real[~spec.zero])) if (~spec.zero).any()
                else float("nan"),
                "n_zero": spec.n_zero,
                "stable": int(spec.is_stable_apart_from_rigid_body())}


def modal_frequencies(model: Model, n_modes: int = 12) -> dict[str, Any]:
    """Plain (one model at a time) analysis through :func:`railrig.modal_analysis`.

    Returns ``frequency_hz`` and ``damping_ratio`` of the lowest ``n_modes`` modes in
    increasing natural frequency (NaN-padded), as :class:`ModalSummary` does.
    """
    from ..analysis.modal import modal_analysis

    modes = sorted(modal_analysis(model).modes, key=lambda m: m.natural_frequency_hz)
    freq = np.full(n_modes, np.nan)
    damp = np.full(n_modes, np.nan)
    k = min(n_modes, len(modes))
    freq[:k] = [m.natural_frequency_hz for m in modes[:k]]
    damp[:k] = [m.damping_ratio for m in modes[:k]]
    return {"frequency_hz": freq, "damping_ratio": damp}


def modal_summary(n_modes: int = 12, speed: float | None = None) -> ModalSummary:
    """The batched :class:`ModalSummary` analysis (see there)."""
    return ModalSummary(n_modes=int(n_modes), speed=speed)


# --------------------------------------------------------------------------- worker side
def _build(model: Model, case: Case, mode: str, builder: Callable | None = None) -> Any:
    if builder is not None:
        return builder(case.model if case.model is not None else model, dict(case.values))
    if case.model is not None:
        return case.model
    if mode == "factor":
        out = model
        for path, factor in case.values:
            out = scale_parameter(out, path, factor)
        return out
    return model.with_parameters(dict(case.values))


def _error_text(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}".strip()


def _flatten(result: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if not isinstance(result, Mapping):
        raise AnalysisError(f"the analysis must return a dict of scalars/arrays, "
                            f"got {type(result).__name__}")
    for name, value in result.items():
        arr = np.asarray(value)
        if arr.dtype.kind == "c":
            out[f"{name}.real"] = _column_value(arr.real)
            out[f"{name}.imag"] = _column_value(arr.imag)
        elif arr.dtype.kind in "biuf":
            out[str(name)] = _column_value(arr.astype(float))
        elif arr.dtype.kind in "UO" and arr.ndim == 0:
            out[str(name)] = str(value)
        else:
            raise AnalysisError(f"analysis result '{name}': expected a number or a numeric "
                                f"array, got {arr.dtype}")
    return out


def _column_value(arr: np.ndarray):
    return float(arr) if arr.ndim == 0 else [float(v) for v in arr.ravel()]


def run_chunk(model: Model, cases: Sequence[Case], analysis: Callable, mode: str,
              chunk: int, builder: Callable | None = None) -> list[dict[str, Any]]:
    """Compute one chunk (the Dask task): one row per case, failures recorded.

    Public so that it can be used for debugging a single chunk; the sweep calls it.  BLAS runs
    single-threaded inside a chunk: the matrices of one case are small (tens to hundreds of
    rows), where threads only contend, and the parallelism is across chunks.
    """
    from ..analysis.numerics import one_thread

    with one_thread(blas_only=False):
        return _run_chunk(model, cases, analysis, mode, chunk, builder)


def _run_chunk(model, cases, analysis, mode, chunk, builder) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    built: list[Model | None] = []
    errors: list[str] = []
    for case in cases:
        try:
            built.append(_build(model, case, mode, builder))
            errors.append("")
        except Exception as err:  # noqa: BLE001 - a bad case is recorded, not fatal
            built.append(None)
            errors.append(_error_text(err))
    results: list[dict[str, Any] | None] = [None] * len(cases)
    good = [i for i, m in enumerate(built) if m is not None]
    if getattr(analysis, "batched", False) and good:
        try:
            batch = analysis([built[i] for i in good])
            for i, res in zip(good, batch, strict=True):
                results[i] = _flatten(res)
            good = []
        except Exception:  # noqa: BLE001 - retry one by one to isolate the failing cases
            pass
    for i in good:
        try:
            if getattr(analysis, "batched", False):
                results[i] = _flatten(analysis([built[i]])[0])
            else:
                results[i] = _flatten(analysis(built[i]))
        except Exception as err:  # noqa: BLE001
            errors[i] = _error_text(err)
    for case, res, err in zip(cases, results, errors, strict=True):
        row: dict[str, Any] = {"case": case.index, "chunk": chunk}
        for path, value in case.values:
            row[f"param:{path}"] = float(value)
        row["status"] = "ok" if res is not None else "failed"
        row["error"] = err
        row.update(res or {})
        rows.append(row)
    return rows


# --------------------------------------------------------------------------- store
def _fingerprint(spec: dict[str, Any]) -> str:
    text = json.dumps(spec, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _analysis_name(analysis: Callable) -> str:
    if isinstance(analysis, ModalSummary):
        return repr(analysis)
    fn = getattr(analysis, "func", analysis)  # functools.partial
    name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"
    extra = ""
    if hasattr(analysis, "args") or hasattr(analysis, "keywords"):
        extra = repr((getattr(analysis, "args", ()), getattr(analysis, "keywords", {})))
    return name + extra


def _model_spec(model: Model) -> Any:
    return model.to_dict()


def _chunk_path(store: Path, chunk: int) -> Path:
    return store / f"chunk-{chunk:05d}.parquet"


def _write_chunk(store: Path, chunk: int, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    names: dict[str, None] = {}
    for row in rows:  # the union of the columns, in first-seen order (failed rows lack results)
        names.update(dict.fromkeys(row))
    table = pa.Table.from_pylist([{n: row.get(n) for n in names} for row in rows])
    with atomic_path(_chunk_path(store, chunk)) as tmp:
        pq.write_table(table, tmp)


def _read_chunks(store: Path, chunks: Iterable[int]):
    import pandas as pd
    import pyarrow.parquet as pq

    frames = [pq.read_table(_chunk_path(store, c)).to_pandas() for c in chunks]
    if not frames:
        return pd.DataFrame({"case": [], "chunk": [], "status": [], "error": []})
    frames = [f for f in frames if len(f)]
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    return table.sort_values("case", kind="stable").reset_index(drop=True)


@dataclass(frozen=True)
class SweepResult:
    """The outcome of :func:`run_sweep`.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per case, sorted by ``case`` (see the module docstring for the columns).
    store : Path or None
        The directory holding the Parquet chunks and ``manifest.json``.
    n_cases, n_failed : int
        Cases in the sweep, cases whose analysis failed.
    chunks_computed, chunks_reused : tuple of int
        Chunks computed by this run and chunks read back from an earlier, interrupted run.
    elapsed_s : float
        Wall-clock time of this run (s).
    """

    table: Any
    store: Path | None
    n_cases: int
    n_failed: int
    chunks_computed: tuple[int, ...]
    chunks_reused: tuple[int, ...]
    elapsed_s: float
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def cases_per_second(self) -> float:
        """Cases computed by this run per second of wall-clock time."""
        n = int(self.table["chunk"].isin(self.chunks_computed).sum()) if len(self.table) else 0
        return n / self.elapsed_s if self.elapsed_s > 0 else float("nan")

    def column(self, name: str) -> np.ndarray:
        """A result column as a float array ``(n_cases, ...)``; failed cases are NaN."""
        from ..errors import check_labels

        check_labels("sweep column", [name], list(self.table.columns))
        values = self.table[name].to_list()
        sample = next((v for v in values if v is not None and not _isnan(v)), None)
        if isinstance(sample, list | np.ndarray):
            width = len(sample)
            return np.array([np.asarray(v, float) if v is not None and not _isnan(v)
                             else np.full(width, np.nan) for v in values])
        return np.array([np.nan if v is None else float(v) for v in values])


def _isnan(v: Any) -> bool:
    return isinstance(v, float) and v != v


# --------------------------------------------------------------------------- runner
def _make_cases(model: Model, cases: Sequence[Mapping[str, float] | Model]) -> list[Case]:
    out: list[Case] = []
    for i, c in enumerate(cases):
        if isinstance(c, Model):
            out.append(Case(i, (("variant", float(i)),), c))
        elif isinstance(c, Mapping):
            out.append(Case(i, tuple((str(k), float(v)) for k, v in c.items())))
        else:
            raise InputError(f"sweep case {i}: expected a dict of parameter values or a Model, "
                             f"got {type(c).__name__}")
    return out


def run_sweep(
    model: Model,
    cases: Sequence[Mapping[str, float] | Model],
    analysis: Callable,
    *,
    store: str | Path | None = None,
    mode: Literal["value", "factor"] = "value",
    chunk_size: int = 32,
    scheduler: Any = None,
    n_workers: int = 2,
    progress: bool = True,
    max_chunks: int | None = None,
    builder: Callable[[Model, dict[str, float]], Any] | None = None,
) -> SweepResult:
    """Run ``analysis`` on every case, on Dask, streaming rows to a Parquet store.

    Parameters
    ----------
    model : Model
        The base model; each case changes it by path (see :meth:`Model.with_parameter`).
    cases : sequence of dict or Model
        Parameter sets ``{path: value}`` (from :func:`grid`, :func:`monte_carlo`,
        :func:`latin_hypercube` or written by hand) or complete model variants.
    analysis : callable
        ``f(model) -> {name: scalar or array}``, or a :func:`batched` ``f(models) -> list``.
        It must be picklable (a module-level function, a :class:`functools.partial` of one,
        or a frozen dataclass such as :class:`ModalSummary`) and importable on the workers.
    store : path, optional
        Directory of the Parquet chunks and manifest (created).  Without it nothing is saved
        and nothing can be resumed.  An existing store of the same sweep is resumed; a store of
        a different sweep raises :class:`ModelError`.
    mode : {"value", "factor"}
        The case values are parameter values, or factors applied to the base model's values.
    chunk_size : int
        Cases per Dask task.
    scheduler : None, "serial", str or distributed.Client
        See the module docstring.
    n_workers : int
        Worker processes of the local cluster (``scheduler=None``).
    progress : bool
        Show a progress bar (tqdm, on standard error) over cases.
    max_chunks : int, optional
        Compute at most this many missing chunks, then return (a deliberate partial run).
    builder : callable, optional
        ``builder(model, values) -> object`` replaces the parameter changes: the analysis gets
        whatever it returns (e.g. :func:`railrig.diagnosis.faults.build_case`, a faulted model with
        its
        operating condition).  ``mode`` is then ignored.  Picklable, like ``analysis``.

    Returns
    -------
    SweepResult
    """
    t0 = time.perf_counter()
    if mode not in ("value", "factor"):
        raise InputError(f"sweep mode must be 'value' or 'factor', got '{mode}'")
    if int(chunk_size) < 1:
        raise InputError(f"chunk_size must be >= 1, got {chunk_size}")
    all_cases = _make_cases(model, cases)
    chunk_size = int(chunk_size)
    chunks = [all_cases[i:i + chunk_size] for i in range(0, len(all_cases), chunk_size)]
    spec = {
        "format": STORE_FORMAT,
        "model": _model_spec(model),
        "cases": [[list(c.values), _model_spec(c.model) if c.model else None]
                  for c in all_cases],
        "analysis": _analysis_name(analysis),
        "mode": mode,
        "chunk_size": chunk_size,
        "builder": _analysis_name(builder) if builder is not None else None,
    }
    fingerprint = _fingerprint(spec)
    done: set[int] = set()
    store_path = Path(store) if store is not None else None
    if store_path is not None:
        done = _open_store(store_path, spec, fingerprint, len(all_cases), len(chunks))
    todo = [c for c in range(len(chunks)) if c not in done]
    if max_chunks is not None:
        todo = todo[: int(max_chunks)]
    computed: list[int] = []
    memory: dict[int, list[dict[str, Any]]] = {}

    def finish(chunk: int, rows: list[dict[str, Any]]) -> None:
        if store_path is not None:
            _write_chunk(store_path, chunk, rows)
        else:
            memory[chunk] = rows
        computed.append(chunk)

    bar = _progress(progress, len(all_cases), sum(len(chunks[c]) for c in done))
    try:
        if scheduler == "serial":
            for c in todo:
                finish(c, run_chunk(model, chunks[c], analysis, mode, c, builder))
                bar.update(len(chunks[c]))
        elif todo:
            _run_distributed(model, chunks, todo, analysis, mode, scheduler, n_workers,
                             finish, bar, builder)
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    if store_path is not None:
        table = _read_chunks(store_path, sorted(done | set(computed)))
    else:
        import pandas as pd

        rows = [r for c in sorted(memory) for r in memory[c]]
        table = pd.DataFrame(rows).sort_values("case", kind="stable").reset_index(drop=True) \
            if rows else pd.DataFrame({"case": [], "chunk": [], "status": [], "error": []})
    n_failed = int((table["status"] == "failed").sum()) if len(table) else 0
    return SweepResult(table=table, store=store_path, n_cases=len(all_cases), n_failed=n_failed,
                       chunks_computed=tuple(sorted(computed)), chunks_reused=tuple(sorted(done)),
                       elapsed_s=elapsed, meta={"fingerprint": fingerprint,
                                                "n_chunks": len(chunks),
                                                "analysis": spec["analysis"]})


def _progress(enabled: bool, total: int, initial: int):
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, unit="case", desc="sweep", disable=not enabled,
                leave=False)


def _open_store(store: Path, spec: dict, fingerprint: str, n_cases: int, n_chunks: int
                ) -> set[int]:
    store.mkdir(parents=True, exist_ok=True)
    manifest = store / "manifest.json"
    if manifest.exists():
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if old.get("fingerprint") != fingerprint:
            raise InputError(
                f"sweep store '{store}' holds a different sweep (fingerprint "
                f"{old.get('fingerprint')}, this one {fingerprint}): use another directory or "
                "delete it")
    else:
        atomic_write_text(manifest, json.dumps({
            "format": STORE_FORMAT, "fingerprint": fingerprint, "n_cases": n_cases,
            "n_chunks": n_chunks, "chunk_size": spec["chunk_size"], "mode": spec["mode"],
            "analysis": spec["analysis"], "model": spec["model"].get("name"),
            "parameters": sorted({p for c in spec["cases"] for p, _ in c[0]}),
            "cases": spec["cases"] if all(c[1] is None for c in spec["cases"]) else
            [c[0] for c in spec["cases"]],
        }, indent=1) + "\n")
    return {c for c in range(n_chunks) if _chunk_path(store, c).exists()}


def _run_distributed(model, chunks, todo, analysis, mode, scheduler, n_workers, finish, bar,
                     builder=None):
    from distributed import Client, LocalCluster, as_completed

    own_cluster = None
    if scheduler is None:
        own_cluster = LocalCluster(n_workers=int(n_workers), threads_per_worker=1,
                                   processes=True, dashboard_address=":0")
        client = Client(own_cluster)
    elif isinstance(scheduler, str):
        if not scheduler.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
            raise InputError(f"scheduler '{scheduler}': expected 'serial' or an address such as "
                             "tcp://127.0.0.1:8786")
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as err:
            raise AnalysisError(f"cannot reach the Dask scheduler at {scheduler}: {err}") from err
    else:
        client = scheduler
    try:
        # a key of its own for every sweep (hash=False): with the default content hash, two
        # sweeps of the same model on one client share the key, and the release of the
        # first sweep's future can drop the data the second sweep's tasks depend on
        # ("lost dependencies")
        [model_future] = client.scatter([model], broadcast=True, hash=False)
        futures = {
            client.submit(run_chunk, model_future, chunks[c], analysis, mode, c, builder,
                          pure=False,
                          key=f"railrig-sweep-chunk-{c}-{time.monotonic_ns()}"): c
            for c in todo
        }
        for fut in as_completed(futures):
            c = futures[fut]
            finish(c, fut.result())
            bar.update(len(chunks[c]))
    finally:
        if scheduler is None or isinstance(scheduler, str):
            client.close()
        if own_cluster is not None:
            own_cluster.close()


def read_sweep(store: str | Path) -> SweepResult:
    """Read a sweep store (complete or not) back as a :class:`SweepResult`."""
    store = Path(store)
    manifest = store / "manifest.json"
    if not manifest.exists():
        raise InputError(f"'{store}' is not a sweep store: no manifest.json")
    info = json.loads(manifest.read_text(encoding="utf-8"))
    done = [c for c in range(int(info["n_chunks"])) if _chunk_path(store, c).exists()]
    table = _read_chunks(store, done)
    n_failed = int((table["status"] == "failed").sum()) if len(table) else 0
    return SweepResult(table=table, store=store, n_cases=int(info["n_cases"]), n_failed=n_failed,
                       chunks_computed=(), chunks_reused=tuple(done), elapsed_s=0.0,
                       meta=dict(info))
