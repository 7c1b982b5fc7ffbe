"""The true-loop gamma of fixed gains on four floating-point paths (issue 28 item 2).

For each paper case, the designs of the committed reference (``artifacts/reference/<case>/
synthesis_gains.csv``) and the printed gains, with the gains fixed: ``ica_analysis.analyse``
(the minimising passes and their fallback rungs) and ``ica_analysis.gamma_interval`` (one
bracketing search, its upper end a re-checked certificate). Each path is its own process:
the default OpenBLAS core type, ``OPENBLAS_CORETYPE=Sandybridge`` and ``Prescott``, and
Clarabel's qdldl factorisation (``LFC_DIRECT_SOLVE_METHOD=qdldl``); the solve memo is off, so
every path solves. Prints one table and whether every design's intervals overlap across the
paths; writes ``bench/results/gamma_paths.csv``. Not run by ``make bench`` (one process per
path, ~1 min): ``python bench/gamma_paths.py``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATHS = {"default": {}, "sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
         "prescott": {"OPENBLAS_CORETYPE": "Prescott"}, "qdldl": {"LFC_DIRECT_SOLVE_METHOD": "qdldl"}}


def measure() -> list[dict]:
    """This process's path: every (case, design) with analyse's gamma and the interval."""
    import pandas as pd

    from pipeline.model.design import from_frame, from_published
    from pipeline.model.plant import build_plant
    from pipeline.paper.cases import load_case
    from pipeline.synthesis import dissipative
    from pipeline.synthesis.ica_analysis import analyse, gamma_interval
    from pipeline.synthesis.sound import output_matrices

    rows = []
    for name in ("case1", "case2"):
        case = load_case(ROOT / "paper_cases" / f"{name}.toml")
        plant = build_plant(case.system)
        Cx, Ce = output_matrices(case, plant.n_areas)
        areas = dissipative.area_data(plant, Cx, Ce, case.system.T)
        gains = pd.read_csv(ROOT / "artifacts" / "reference" / name / "synthesis_gains.csv")
        designs = [from_published(case.published, plant)] + [from_frame(gains, d) for d in gains["design"].unique()]
        for d in designs:
            K, L1 = [a["K"] for a in d.areas], [a["L1"] for a in d.areas]
            a = analyse(areas, K, L1)
            r = gamma_interval(areas, K, L1)
            rows.append({"case": name, "design": d.name, "analyse": a["gamma"], "lo": r["gamma_lo"],
                         "hi": r["gamma_hi"], "probes": len(r["probes"])})
    return rows


def main() -> int:
    if "--measure" in sys.argv:
        print(json.dumps(measure()))
        return 0
    import pandas as pd

    frames = []
    for path, env in PATHS.items():
        e = dict(os.environ, LFC_SOLVE_MEMO="0", **env)
        out = subprocess.run([sys.executable, __file__, "--measure"], env=e, cwd=ROOT, capture_output=True,
                             text=True, check=True)
        frames.append(pd.DataFrame(json.loads(out.stdout.strip().splitlines()[-1])).assign(path=path))
    df = pd.concat(frames, ignore_index=True)
    (ROOT / "bench" / "results").mkdir(exist_ok=True)
    df.to_csv(ROOT / "bench" / "results" / "gamma_paths.csv", index=False)
    pd.set_option("display.width", 200)
    print(df.pivot_table(index=["case", "design"], columns="path", values=["analyse", "lo", "hi"]).to_string())
    overlap = df.groupby(["case", "design"]).apply(lambda g: g["lo"].max() <= g["hi"].min(), include_groups=False)
    print("\nintervals overlap on every path:", bool(overlap.all()))
    print(overlap.to_string())
    return 0 if overlap.all() else 1


if __name__ == "__main__":
    sys.exit(main())
