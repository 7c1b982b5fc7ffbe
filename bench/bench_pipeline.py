"""Whole pipeline: cold and warm ``reproduce``, side by side, per stage, in one run.

Run with ``make bench`` (or ``python bench/bench_pipeline.py``). Both runs are what a user types,
``python -m pipeline reproduce --out DIR``, each in a fresh interpreter (imports included, the
venv present):

* cold: into an empty folder, so every stage runs (independent stages side by side on the
  process pool: ``pipeline.run.stages``' stage graph);
* warm: the same command again on that folder, so every stage is checked and skipped;
* cold, one worker: ``LFC_WORKERS=1`` into another empty folder: every stage in the main
  process, one after the other, every study in-process (the serial reference of the graph).

The stage lines the command logs (``<stage> ran|skipped <s>``) are collected and printed as one
table: stage, cold s, warm s, cold-one-worker s; then the sum of the stage times (with the graph,
more than the wall time: stages overlap), the process wall times (interpreter start and imports
included) and CPU times (the machine is shared; CPU time is the steadier measure).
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


def reproduce(out: Path, **env_extra: str) -> tuple[float, float, dict[str, tuple[str, float]], str]:
    """One ``python -m pipeline reproduce`` into ``out``: (wall s, CPU s of the process and its
    workers, {stage: (ran|skipped, s)}, log)."""
    env = dict(os.environ, LFC_PROGRESS="0", **env_extra)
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
        one_wall, one_cpu, one, _ = reproduce(Path(tmp) / "one_worker", LFC_WORKERS="1")
    print(f"{'stage':<26}{'cold (s)':>10}{'warm (s)':>10}{'cold, 1 worker (s)':>20}")
    for name in cold:
        c, w = cold[name], warm.get(name, ("missing", float("nan")))
        o = one.get(name, ("missing", float("nan")))
        print(f"{name:<26}{c[1]:>10.2f}{w[1]:>10.2f}{o[1]:>20.2f}"
              + ("" if (c[0], w[0], o[0]) == ("ran", "skipped", "ran") else f"   ({c[0]} / {w[0]} / {o[0]})"))
    total = [sum(s for _, s in x.values()) for x in (cold, warm, one)]
    print(f"{'sum of stage times':<26}{total[0]:>10.2f}{total[1]:>10.2f}{total[2]:>20.2f}   (stages overlap in the graph)")
    print(f"{'process wall time':<26}{cold_wall:>10.2f}{warm_wall:>10.2f}{one_wall:>20.2f}   "
          "(interpreter start and imports included)")
    print(f"{'process CPU time':<26}{cold_cpu:>10.2f}{warm_cpu:>10.2f}{one_cpu:>20.2f}   (with its pool workers; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
    print(f"reproduce, cold (all stages run):        {cold_wall:7.2f} s")
    print(f"reproduce, warm (all stages skipped):    {warm_wall:7.2f} s")
    print(f"reproduce, cold, one worker (serial):    {one_wall:7.2f} s")


if __name__ == "__main__":
    main()
