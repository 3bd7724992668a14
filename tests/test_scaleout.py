"""The benchmark sweep on a Dask cluster gives the same results as the local run."""

import pandas as pd
import pytest

from stagetrack.config import BenchConfig
from stagetrack.errors import DataError
from stagetrack.experiments import run_benchmark

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")


def test_sweep_on_a_local_dask_cluster_equals_the_local_run():
    config = dict(methods=["baseline", "baseline-prob", "hmm"], tasks=["lack_side_table", "ha4m_gear_train"],
                  noise=[0.0, 0.3], seeds=2, split_seeds=2, synthetic_trials=8)
    local = run_benchmark(BenchConfig(**config, n_jobs=1), progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        remote = run_benchmark(BenchConfig(**config, scheduler=cluster.scheduler_address), progress=False)
    # split seeds x tasks x noise levels x noise seeds x methods x test trials
    assert len(local.per_trial) == 2 * 2 * 2 * 2 * 3 * 2
    pd.testing.assert_frame_equal(local.per_trial, remote.per_trial)
    assert local.confusions.keys() == remote.confusions.keys()
    assert all((local.confusions[k] == remote.confusions[k]).all() for k in local.confusions)


def test_an_unreachable_scheduler_is_one_clear_error_before_any_fitting(monkeypatch):
    monkeypatch.setattr("stagetrack.scaleout.CONNECT_TIMEOUT_S", 0.5)
    monkeypatch.setattr("stagetrack.experiments.fit_trackers", lambda *args: pytest.fail("fitted before connecting"))
    with pytest.raises(DataError, match="tcp://127.0.0.1:9: cannot reach a Dask scheduler"):
        run_benchmark(BenchConfig(methods=["baseline"], tasks=["lack_side_table"], synthetic_trials=4, seeds=1,
                                  scheduler="tcp://127.0.0.1:9"), progress=False)
