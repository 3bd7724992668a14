"""Benchmark sweeps on a Dask cluster: joblib's Dask backend around the benchmark's parallel scoring.

The benchmark scores its test trials with one joblib ``Parallel`` call
(:func:`stagetrack.experiments.run_benchmark`); under :func:`cluster_backend` that call sends its
jobs to the workers of a Dask scheduler instead of local processes. Jobs and results are the same
objects either way, so a run on a cluster gives the same results as a local one.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

from stagetrack.errors import DataError

#: Seconds to wait for the scheduler before giving up.
CONNECT_TIMEOUT_S = 5


@contextmanager
def cluster(scheduler: str | None) -> Iterator[object | None]:
    """The Dask client of the scheduler at ``scheduler`` while the context lasts; None: no cluster.

    It connects on entering, so that a bad address fails before any tracker is fitted.
    """
    if scheduler is None:
        yield None
        return
    try:
        from dask.distributed import Client
    except ImportError as error:
        raise DataError("--scheduler needs the dask extra: pip install 'stagetrack[dask]'") from error
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as error:
        raise DataError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({error})") from error
    with client:
        yield client


def cluster_backend(client: object | None):
    """A context in which joblib runs on the cluster of ``client`` (from :func:`cluster`); None: joblib's local default."""
    if client is None:
        return nullcontext()
    from joblib import parallel_config

    return parallel_config(backend="dask", client=client)
