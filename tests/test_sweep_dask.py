"""``furuta sweep --scheduler``: a real ``dask.distributed.LocalCluster`` with two worker
processes gives exactly the local backend's table, also when a sweep started locally is
finished on the cluster."""

from __future__ import annotations

import json
import os

import pyarrow.parquet as pq
import pytest

import furuta.studies.sweep.backends as sb
from furuta.cli import main
from furuta.studies.sweep.store import CHUNK_DIR

distributed = pytest.importorskip("distributed")

# 4 gains x 3 samples of a mismatched plant and a random start near upright: 12 runs of 2 s.
SPEC = ["--param", "k_theta=30:60:4", "--sample", "alpha0=2.7:3.6", "--sample",
        "mc_Lp=-15:15", "--samples", "3", "--seed", "11", "--t-final", "2", "--chunk-size", "2",
        "--quiet"]


def table(out):
    return pq.read_table(os.path.join(out, "runs.parquet"))


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, silence_logs=50) as c:
        yield c


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert main(["sweep", *SPEC, "--out", str(out)]) == 0
    return out


def test_cluster_table_equals_local_table(cluster, local, tmp_path):
    out = tmp_path / "dask"
    assert main(["sweep", *SPEC, "--out", str(out), "--scheduler",
                 cluster.scheduler_address]) == 0
    a, b = table(out), table(local)
    assert a.num_rows == 12 and a.equals(b)
    assert sorted(os.listdir(out / CHUNK_DIR)) == sorted(os.listdir(local / CHUNK_DIR))
    # each worker process got the kernel ready once, and the summary says what it cost
    ready = json.loads((out / "summary.json").read_text())["timing"]["kernel_ready_s"]
    assert sorted(ready) == sorted(cluster.scheduler_info["workers"])
    assert all(s > 0.0 for s in ready.values())
    again = sb.DaskBackend(cluster.scheduler_address)
    try:  # asked again, every worker reports its first (and only) preparation
        assert again.kernel_ready() == ready
    finally:
        again.close()
    assert list(json.loads((local / "summary.json").read_text())["timing"]["kernel_ready_s"]
                ) == ["this machine"]


def test_sweep_started_locally_finishes_on_the_cluster(cluster, local, tmp_path, monkeypatch):
    out = tmp_path / "mixed"
    real = sb.LocalBackend.run

    def three_then_interrupt(self, defn_json, chunks):
        for i, item in enumerate(real(self, defn_json, chunks)):
            if i == 3:
                raise KeyboardInterrupt
            yield item

    monkeypatch.setattr(sb.LocalBackend, "run", three_then_interrupt)
    assert main(["sweep", *SPEC, "--out", str(out)]) == 130
    assert len(os.listdir(out / CHUNK_DIR)) == 3
    assert main(["sweep", *SPEC, "--out", str(out), "--resume", "--scheduler",
                 cluster.scheduler_address]) == 0
    assert table(out).equals(table(local))
