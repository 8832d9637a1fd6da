"""Shared pytest set-up: makes tests/ importable (gallery, matching), keeps matplotlib headless
and runs the suite with one BLAS thread (the matrices are small; threads only contend on 2
cores).  ``RAILRIG_TEST_BLAS_THREADS=N`` runs it with N BLAS threads instead (the portability
check runs once with 2: threaded kernels split and sum in another order)."""

import importlib.util
import os
import pathlib
import sys

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
sys.path.insert(0, os.path.dirname(__file__))


def blas_threads() -> int:
    """BLAS threads for the test session (``RAILRIG_TEST_BLAS_THREADS``, default 1)."""
    raw = os.environ.get("RAILRIG_TEST_BLAS_THREADS", "1")
    try:
        n = int(raw)
    except ValueError:
        raise pytest.UsageError(f"RAILRIG_TEST_BLAS_THREADS={raw!r}: expected a positive "
                                "integer") from None
    if n < 1:
        raise pytest.UsageError(f"RAILRIG_TEST_BLAS_THREADS={raw!r}: expected >= 1")
    return n


@pytest.fixture(autouse=True, scope="session")
def _blas_threads():
    from threadpoolctl import threadpool_limits

    with threadpool_limits(blas_threads()):
        yield


@pytest.fixture(scope="session")
def benchmark_models():
    """The model generators of ``benchmarks/models.py`` (random-coupled bodies, chains, trains
    of flexible coaches), loaded as a module: the benchmark families at test sizes."""
    path = pathlib.Path(__file__).resolve().parents[1] / "benchmarks" / "models.py"
    spec = importlib.util.spec_from_file_location("bench_models", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
