"""The studies' runner: same rows in task order whatever executes them (in-process, the local
process pool, a Dask LocalCluster); seeds per task; the cost rule; BLAS pinning; errors."""
from __future__ import annotations

import dataclasses
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from pipeline.infra import parallel as runner

CASE1 = None


def numeric_task(task: tuple[int, int]) -> tuple[int, float, float]:
    """Seeded, LMI-free: a random 12x12 SPD solve and an eigenvalue (seed from the task only)."""
    index, seed = task
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 12))
    S = A @ A.T + 12 * np.eye(12)
    x = np.linalg.solve(S, rng.normal(size=12))
    return index, float(x @ x), float(np.linalg.eigvalsh(S)[0])


def hinf_task(task: tuple[int, float]) -> tuple[int, float]:
    """A small real task: the H-inf norm of Eq. (14)'s loop (published Case 1 gains, conserved
    mode removed) with every area's T_g scaled by ``scale``."""
    from pipeline.model import closedloop
    from pipeline.verify import hinf
    from pipeline.paper.cases import load_case
    from pipeline.model.design import from_published
    from pipeline.model.plant import build_plant, conserved_tie_mode
    from conftest import CASES

    seed, scale = task
    case = load_case(CASES / "case1.toml")
    system = dataclasses.replace(case.system, areas=tuple(dataclasses.replace(a, T_g=a.T_g * scale)
                                                           for a in case.system.areas))
    plant = build_plant(system)
    d = from_published(case.published, plant)
    A, B, C = closedloop.composite(plant, d)
    W = conserved_tie_mode(plant)
    red = hinf.remove_conserved(A, B, C, np.vstack([W, np.zeros_like(W)]))
    return seed, hinf.hinf_norm(red.A, red.B, red.C)[0]


def failing_task(i: int) -> int:
    if i == 3:
        raise RuntimeError("task 3 failed")
    return i


def blas_threads(_=None) -> int:
    from threadpoolctl import threadpool_info

    return max([p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] or [1])


def _tasks(n=40):
    ss = np.random.SeedSequence(2026)
    return [(i, int(s.generate_state(1)[0])) for i, s in enumerate(ss.spawn(n))]


def test_in_process_is_the_reference_order_and_values():
    tasks = _tasks()
    got = runner.map_tasks(numeric_task, tasks, desc="numeric")
    assert got == [numeric_task(t) for t in tasks]
    assert [g[0] for g in got] == list(range(len(tasks)))
    assert runner.map_tasks(numeric_task, []) == []


def test_any_executor_gives_the_same_rows_in_task_order():
    """Chunks complete out of order on a thread pool; the rows still come back in task order."""
    tasks = _tasks(60)
    ref = [numeric_task(t) for t in tasks]
    with ThreadPoolExecutor(3) as ex:
        assert runner.map_tasks(numeric_task, tasks, executor=ex, cost_s=1e-4) == ref
        assert runner.map_tasks(numeric_task, tasks, executor=ex, cost_s=10.0) == ref


def test_task_error_is_raised_in_the_caller():
    with pytest.raises(RuntimeError, match="task 3"):
        runner.map_tasks(failing_task, list(range(6)))
    with ThreadPoolExecutor(2) as ex, pytest.raises(RuntimeError, match="task 3"):
        runner.map_tasks(failing_task, list(range(6)), executor=ex)


def test_cost_rule(monkeypatch):
    monkeypatch.delenv(runner.ENV_DASK, raising=False)
    monkeypatch.setitem(runner._config, "workers", 2)
    monkeypatch.setitem(runner._state, "pool", None)
    monkeypatch.setattr(runner, "local_pool", lambda workers=None: "POOL")
    assert runner.get_executor(1, cost_s=100.0) is None            # one task
    assert runner.get_executor(100, cost_s=0.01) is None           # 1 s of work < POOL_COLD_S
    assert runner.get_executor(100, cost_s=1.0) == "POOL"          # 100 s of work
    assert runner.get_executor(100) is None                        # unknown cost, no pool yet
    monkeypatch.setitem(runner._config, "workers", 1)
    assert runner.get_executor(100, cost_s=1.0) is None            # one worker
    monkeypatch.setitem(runner._config, "workers", 2)
    monkeypatch.setenv(runner._ENV_IN_WORKER, "1")
    assert runner.get_executor(100, cost_s=1.0) is None            # no pool inside a worker


def test_workers_env_is_validated(monkeypatch):
    monkeypatch.setitem(runner._config, "workers", None)
    monkeypatch.setenv(runner.ENV_WORKERS, "3")
    assert runner.n_workers() == 3
    monkeypatch.setenv(runner.ENV_WORKERS, "zero")
    with pytest.raises(ValueError, match="LFC_WORKERS"):
        runner.n_workers()


def test_chunks_cover_every_task_once():
    for n, cost, w in [(1, None, 2), (10, 1e-5, 2), (1000, 1e-3, 2), (7, 5.0, 4), (5000, 1e-6, 2)]:
        idx = [i for r in runner._chunks(n, cost, w) for i in r]
        assert idx == list(range(n))
    assert len(runner._chunks(1000, 1e-3, 2)) == 1000 // 50      # ~CHUNK_TARGET_S per chunk
    assert len(runner._chunks(16, 1e-6, 2)) == 8                 # >= 4 chunks per worker


def test_main_process_blas_pinned():
    runner.pin_blas()
    assert blas_threads() == 1
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


def test_dask_local_cluster_rows_identical_to_in_process():
    """The same study on a distributed.LocalCluster (threads, loopback only) through
    ``configure(dask_address=...)``, i.e. Client(address).get_executor(): identical rows."""
    distributed = pytest.importorskip("distributed")
    tasks = _tasks(40)
    real = [(100 + k, s) for k, s in enumerate((0.8, 1.0, 1.25))]
    ref_num = runner.map_tasks(numeric_task, tasks)
    ref_real = [hinf_task(t) for t in real]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, host="127.0.0.1", protocol="tcp",
                                  dashboard_address=None) as cluster:
        runner.configure(dask_address=cluster.scheduler_address)
        try:
            assert runner.get_executor(len(tasks)) is not None
            assert runner.map_tasks(numeric_task, tasks, desc="dask numeric") == ref_num
            assert runner.map_tasks(hinf_task, real, desc="dask hinf") == ref_real
        finally:
            runner.configure()
            runner._close_client()
    norms = [r[1] for r in ref_real]
    assert np.isfinite(norms).all() and len(set(norms)) == len(norms)   # the perturbation matters


@pytest.mark.slow
def test_dask_process_workers_and_local_pool_identical_rows():
    """Heavier: Dask worker processes (spawned, loopback) and the runner's own spawn pool;
    both give the in-process rows, and the pool's workers have one BLAS thread."""
    distributed = pytest.importorskip("distributed")
    tasks = _tasks(30)
    real = [(200 + k, s) for k, s in enumerate((0.9, 1.1))]
    ref = [numeric_task(t) for t in tasks], [hinf_task(t) for t in real]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ex = client.get_executor()
        assert runner.map_tasks(numeric_task, tasks, executor=ex) == ref[0]
        assert runner.map_tasks(hinf_task, real, executor=ex) == ref[1]
    pool = runner.local_pool(2)
    try:
        assert runner.map_tasks(numeric_task, tasks, executor=pool) == ref[0]
        assert runner.map_tasks(hinf_task, real, executor=pool) == ref[1]
        assert set(runner.map_tasks(blas_threads, list(range(4)), executor=pool)) == {1}
        assert runner.local_pool(2) is pool                     # reused, not restarted
    finally:
        runner.shutdown()
