"""pipeline.synthesis.sound: a design the pipeline calls certified for Eq. (14) IS, on the true loop, at N > 3.

Issue 18 item 1: for every design the pipeline calls certified (certified_loop = true_loop), on the
chain and the ring of 10 and 20 areas (Table 1's areas repeated, bench/bench_scaling.py's systems),
the true loop Eq. (14) (Delta A in both equations, conserved mode removed) has its H-inf norm below
gamma and every other eigenvalue in the open left half-plane. (N = 3, both cases, with the strips of
Theorem 3: tests/run/test_pipeline.py, on the end-to-end run's own designs.)

The designs here stop after phase 1 (``steps=0``: the first point the certificate accepts, no rule
steps): what is tested is the certificate's soundness, which the rule's steps do not change (every
accepted step is re-certified by the same check), at a fraction of the time.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_scaling
    finally:
        sys.path.pop(0)
    return bench_scaling


@pytest.mark.parametrize("topology,n", [("chain", 10), ("ring", 10), ("chain", 20), ("ring", 20)])
def test_certified_means_the_true_loop_meets_gamma_at_n_areas(case1, topology, n):
    from pipeline.verify import verification as checks
    from pipeline.synthesis import sound
    from pipeline.model.closedloop import composite
    from pipeline.verify.eigen import conserved_mask
    from pipeline.model.plant import build_plant, conserved_tie_mode

    case = _bench().n_area_case(case1, n, topology)
    plant = build_plant(case.system)
    d, cert, _ = sound.design(plant, case, steps=0, map_fn=lambda f, ts: list(map(f, ts)))
    assert cert["certified_loop"] == "true_loop"
    assert cert["certified"], cert["reason"]
    Cx, Ce = sound.output_matrices(case, n)
    h = checks.hinf_of(plant, d, Cx, Ce, crosscheck=False)
    assert h["stable"] and h["norm"] < cert["parameters"]["gamma"] <= case.gamma
    W = conserved_tie_mode(plant)
    eig, flag = conserved_mask(composite(plant, d)[0], np.vstack([W, np.zeros_like(W)]))
    assert flag.sum() == 1
    assert eig[~flag].real.max() < 0
    # the certificate's own numbers are what a reviewer re-checks: every LMI at the margin
    assert all(c["margin"] <= -cert["margin"] / 2 for c in cert["checks"].values())


def test_an_uncertified_result_is_reported_not_raised(case1, monkeypatch):
    """gamma far below what the certificate can prove: phase 1 ends without a certified point, and the
    design says so (certified false, a reason) instead of returning gains (one feasibility step: the
    outcome, not the search, is tested)."""
    from pipeline.synthesis import sound
    from pipeline.model.plant import build_plant

    monkeypatch.setattr(sound, "FEASIBILITY_STEPS", 1)
    plant = build_plant(case1.system)
    d, cert, _ = sound.design(plant, case1, gamma=0.05, steps=0, map_fn=lambda f, ts: list(map(f, ts)))
    assert d is None and not cert["certified"]
    assert "after 1 feasibility steps" in cert["reason"]


def test_per_area_steps_on_a_dask_cluster_give_the_in_process_gains(case1):
    """Issue 18 item 5: the per-area path through ``infra.parallel`` (here a distributed.LocalCluster
    as the executor, loopback only) gives the same design, bit for bit, as the areas solved in-process:
    the areas are independent problems, whatever runs them. One rule step (the path, not the rule,
    is under test)."""
    distributed = pytest.importorskip("distributed")
    from pipeline.synthesis import sound
    from pipeline.model.plant import build_plant
    from pipeline.infra import parallel as runner

    plant = build_plant(case1.system)
    ref, cref, _ = sound.design(plant, case1, steps=1, map_fn=lambda f, ts: list(map(f, ts)))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, host="127.0.0.1",
                                  protocol="tcp", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ex = client.get_executor()
        ran = []

        def on_cluster(fn, tasks):
            tasks = list(tasks)
            ran.append(len(tasks))
            return runner.map_tasks(fn, tasks, executor=ex)

        d, cert, _ = sound.design(plant, case1, steps=1, map_fn=on_cluster)
    assert ran and sum(ran) >= 3                      # the area steps did run on the cluster
    assert cert["certified"] == cref["certified"] is True
    for a, b in zip(d.areas, ref.areas):
        for m in ("K", "L1"):
            np.testing.assert_array_equal(a[m], b[m])
