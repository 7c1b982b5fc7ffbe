"""Whole pipeline: cold and warm ``reproduce``, side by side, per stage, in one run.

Run with ``make bench`` (or ``python bench/bench_pipeline.py``). Both runs are what a user types,
``python -m pipeline reproduce --out DIR``, each in a fresh interpreter (imports included, the
venv present):

* cold: into an empty folder, so every stage runs;
* warm: the same command again on that folder, so every stage is checked and skipped.

The stage lines the command logs (``<stage> ran|skipped <s>``) are collected and printed as one
table: stage, cold s, warm s; then the totals, the process wall times (interpreter start and
imports included) and CPU times (the machine is shared; CPU time is the steadier measure).
Timings are printed, never asserted.
"""
from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^(?P<stage>\S+)\s+(?P<what>ran|skipped)\s+(?P<s>[0-9.]+) s$")


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def reproduce(out: Path) -> tuple[float, float, dict[str, tuple[str, float]], str]:
    """One ``python -m pipeline reproduce`` into ``out``: (wall s, CPU s of the process and its
    workers, {stage: (ran|skipped, s)}, log)."""
    env = dict(os.environ, LFC_PROGRESS="0")
    t0, c0 = time.perf_counter(), _children_cpu()
    proc = subprocess.run([sys.executable, "-m", "pipeline", "reproduce", "--out", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if proc.returncode != 0:
        sys.stdout.write(proc.stdout + proc.stderr)
        raise SystemExit(f"reproduce failed (exit {proc.returncode})")
    stages = {}
    for line in proc.stderr.splitlines():
        m = LINE.match(line.strip())
        if m:
            stages[m["stage"]] = (m["what"], float(m["s"]))
    return wall, cpu, stages, proc.stderr


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="lfc-bench-") as tmp:
        out = Path(tmp) / "artifacts"
        cold_wall, cold_cpu, cold, _ = reproduce(out)
        warm_wall, warm_cpu, warm, _ = reproduce(out)
    print(f"{'stage':<24}{'cold (s)':>10}{'warm (s)':>10}")
    for name in cold:
        c, w = cold[name], warm.get(name, ("missing", float("nan")))
        print(f"{name:<24}{c[1]:>10.2f}{w[1]:>10.2f}" + ("" if (c[0], w[0]) == ("ran", "skipped")
                                                       else f"   ({c[0]} / {w[0]})"))
    print(f"{'stages, total':<24}{sum(s for _, s in cold.values()):>10.2f}{sum(s for _, s in warm.values()):>10.2f}")
    print(f"{'process wall time':<24}{cold_wall:>10.2f}{warm_wall:>10.2f}   (interpreter start and imports included)")
    print(f"{'process CPU time':<24}{cold_cpu:>10.2f}{warm_cpu:>10.2f}   (with its pool workers; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print(f"reproduce, cold (all stages run):     {cold_wall:7.2f} s")
    print(f"reproduce, warm (all stages skipped): {warm_wall:7.2f} s")


if __name__ == "__main__":
    main()
