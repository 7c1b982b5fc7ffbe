"""Cross-path spread of the older designs: the separated baseline and the formulation sweep's rule designs.

Each numerical path is a separate process with ``LFC_SOLVE_MEMO=0`` (no memo answers) and one
``OPENBLAS_CORETYPE`` (default, Sandybridge, Prescott: Clarabel's factorisations go through scipy's
OpenBLAS, so the core type reaches the solver). Every process writes the gains K_i, L_i1 of every
design, and the driver reports, per design and gain, the largest relative Frobenius difference
||G_path - G_default||_F / ||G_default||_F over the paths (issue 20 item 1).

Run: ``python bench/bench_paths.py [--out bench/results/paths.csv] [--paths default,Sandybridge,Prescott]``
(``--keep DIR`` keeps each path's gains, ``--tables DIR`` tabulates kept ones). K_norm, L1_norm: the
smallest ||G_i||_F of the design over its areas on the default path (a relative spread of a gain
near 0, as the rule's designs with zero outputs have, is not a spread of the design).

Committed: bench/results/paths.csv (this code) and paths_3e1ed32.csv (the same benchmark run at commit
3e1ed32, before the status gate, the fixed margin, the units and the merge decision).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PATHS = ("default", "Sandybridge", "Prescott")


def designs() -> dict:
    """{design name: {"certified", "K", "L1", "gamma"}} of every design of this benchmark."""
    import numpy as np

    from pipeline.synthesis import integrated
    from pipeline.synthesis import separated
    from pipeline.paper.cases import load_case
    from pipeline.infra.errors import SynthesisError
    from pipeline.model.plant import build_plant
    from pipeline.studies.formulations import SWEEP_OUTPUTS
    from pipeline.lmi.variants import VARIANTS

    out = {}
    for cname in ("case1", "case2"):
        case = load_case(ROOT / "paper_cases" / f"{cname}.toml")
        plant = build_plant(case.system)
        t0 = time.process_time()
        try:
            d, cert = separated.separated(plant, case)
            out[f"{cname}/separated"] = {"certified": True, "K": [a["K"].tolist() for a in d.areas],
                                         "L1": [a["L1"].tolist() for a in d.areas],
                                         "gamma": cert["parameters"]["gamma"], "cpu_s": time.process_time() - t0}
        except SynthesisError as err:
            out[f"{cname}/separated"] = {"certified": False, "reason": str(err)[:300]}
        for Cx, Ce in SWEEP_OUTPUTS:
            spec = integrated.case_spec(plant, case, Cx=Cx, Ce=Ce)
            dec = None
            for v in sorted(VARIANTS, key=lambda v: v != "decoupled"):
                hints = (dec.scaling,) if v != "decoupled" and dec is not None and dec.certified else ()
                t0 = time.process_time()
                r = integrated.rule_design(spec, v, hints)
                if v == "decoupled":
                    dec = r.pilot
                key = f"{cname}/sweep/{v}/{Cx}/{Ce}"
                rec = {"certified": bool(r.certified), "cpu_s": time.process_time() - t0,
                       "statuses": [a["status"] for a in r.attempts]}
                if r.certified:
                    rec["K"] = [np.asarray(k).tolist() for k in r.K]
                    rec["L1"] = [np.asarray(l).tolist() for l in r.L1]
                out[key] = rec
    return out


def _worker(dest: str) -> None:
    from pipeline.infra import parallel as runner
    runner.configure(workers=1, progress=False)
    Path(dest).write_text(json.dumps(designs()))


def spread(results: dict) -> list[dict]:
    """Per design and gain: the largest relative Frobenius difference from the first path."""
    import numpy as np

    names = list(results)
    ref = results[names[0]]
    rows = []
    for key, r0 in ref.items():
        row = {"design": key, "certified": "/".join("y" if results[p].get(key, {}).get("certified") else "n"
                                                     for p in names)}
        for g in ("K", "L1"):      # the size of the gains: a relative spread of a gain near 0 is no spread of a design
            row[f"{g}_norm"] = (min(float(np.linalg.norm(np.asarray(x))) for x in r0[g])
                                if r0.get("certified") else float("nan"))
        for g in ("K", "L1"):
            worst = 0.0
            for p in names[1:]:
                r = results[p].get(key, {})
                if not (r0.get("certified") and r.get("certified")):
                    worst = float("nan") if r0.get("certified") != r.get("certified") else worst
                    continue
                for a, b in zip(r0[g], r[g]):
                    a, b = np.asarray(a), np.asarray(b)
                    worst = max(worst, float(np.linalg.norm(b - a) / np.linalg.norm(a)))
            row[g] = worst
        rows.append(row)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker")
    ap.add_argument("--paths", default=",".join(PATHS))
    ap.add_argument("--out")
    ap.add_argument("--keep", help="folder for the per-path results (kept)")
    ap.add_argument("--tables", help="only tabulate the per-path results already in this folder")
    a = ap.parse_args(argv)
    if a.worker:
        _worker(a.worker)
        return 0
    results = {}
    tmp = Path(a.tables or a.keep or tempfile.mkdtemp(prefix="lfc-paths-"))
    tmp.mkdir(parents=True, exist_ok=True)
    for p in a.paths.split(","):
        if a.tables:
            results[p] = json.loads((tmp / f"{p}.json").read_text())
            continue
        env = dict(os.environ, LFC_SOLVE_MEMO="0", LFC_PROGRESS="0")
        env.pop("OPENBLAS_CORETYPE", None)
        if p != "default":
            env["OPENBLAS_CORETYPE"] = p
        dest = tmp / f"{p}.json"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, __file__, "--worker", str(dest)], check=True, env=env, cwd=ROOT)
        print(f"{p}: {time.perf_counter() - t0:.0f} s wall", file=sys.stderr)
        results[p] = json.loads(dest.read_text())
    rows = spread(results)
    import pandas as pd
    df = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_rows", 200):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.1e}"))
    if a.out:
        df.to_csv(a.out, index=False)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
