"""Named, cached stages: ``make reproduce`` runs them in order.

A stage is a thin function from files to files. It declares its inputs (case
files, upstream artifacts, and the source of the code it runs, found from the
package's import graph) and its outputs. Its cache key is the sha256 of all of
those; a stage whose key and outputs match the manifest's record is skipped.
The manifest is rewritten atomically after every stage, so a run killed at any
point leaves a manifest that describes exactly the files on disk, and the
next run redoes only what is missing or stale.
"""
from __future__ import annotations

import ast
import contextlib
import hashlib
import json
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .artifacts import provenance, sha256, write_json
from .cases import Case, load_case

PKG = Path(__file__).resolve().parent
ROOT = PKG.parent
LOCK = ROOT / "requirements.lock"
MANIFEST_VERSION = 1


def case_files(cases_dir: Path) -> list[Path]:
    return sorted(Path(cases_dir).glob("case*.toml"))


# --------------------------------------------------------------------------- code dependencies

def _local_imports(module: str) -> set[str]:
    tree = ast.parse((PKG / f"{module}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("pipeline."):
            out.add(node.module.split(".")[1])
    return {m for m in out if (PKG / f"{m}.py").exists()}


def code_deps(module: str) -> list[Path]:
    """The module's source and every package module it imports, transitively."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_local_imports(m) - seen)
    return sorted(PKG / f"{m}.py" for m in seen)


# --------------------------------------------------------------------------- stages

@dataclass
class Stage:
    name: str                      # e.g. "case2/simulate"
    module: str                    # pipeline module holding the function (for code deps)
    func: Callable[[], list[Path]]
    inputs: list[Path]             # data inputs: case files and upstream artifacts
    outputs: list[Path] = field(default_factory=list)   # filled from what func returns


def _call(module: str, func: str, *args) -> Callable[[], list[Path]]:
    """Import the stage's module only when it runs, so a run that skips is fast."""
    def run():
        import importlib
        return getattr(importlib.import_module(f"pipeline.{module}"), func)(*args)
    return run


def _case_stages(case: Case, out: Path) -> list[Stage]:
    d = out / case.name
    files = list(case.input_files)
    return [
        Stage(f"{case.name}/synthesize", "synthesis", _call("synthesis", "run", case, d), files),
        Stage(f"{case.name}/sweep", "synthesis", _call("synthesis", "run_sweep", case, d), files),
        Stage(f"{case.name}/audit", "audit", _call("audit", "run_with_synthesis", case, d),
              files + [d / "synthesis_gains.csv"]),
        Stage(f"{case.name}/readings", "readings", _call("readings", "run", case, d), files + [d / "gains.csv"]),
        Stage(f"{case.name}/simulate", "simulate", _call("simulate", "run", case, d), files + [d / "gains.csv"]),
        Stage(f"{case.name}/tabulate", "metrics", _call("metrics", "run", case, d), files + [d / "timeseries.mcap"]),
        Stage(f"{case.name}/figures", "figures", _call("figures", "run", case, d),
              files + [d / "timeseries.mcap", d / "eigenvalues.csv"]),
    ]


def _global_stages(cases: list[Case], out: Path, case_outputs: list[Path]) -> list[Stage]:
    files = sorted({p for c in cases for p in c.input_files})
    return [Stage("report", "report", _call("report", "run", cases, out), files + case_outputs)]


def _key(stage: Stage) -> tuple[str, dict[str, str]]:
    hashes = {}
    for p in [*stage.inputs, *code_deps(stage.module), LOCK]:
        hashes[_rel(p)] = sha256(p) if p.exists() else "missing"
    h = hashlib.sha256(stage.name.encode())
    for k in sorted(hashes):
        h.update(f"{k}={hashes[k]}\n".encode())
    return h.hexdigest(), hashes


def _rel(p: Path) -> str:
    p = Path(p).resolve()
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(p)


def _load_manifest(path: Path) -> dict:
    try:
        m = json.loads(path.read_text())
        return m if m.get("version") == MANIFEST_VERSION else {}
    except (OSError, ValueError):
        return {}


def _fresh(record: dict | None, key: str, out: Path) -> bool:
    if not record or record.get("key") != key:
        return False
    for rel, meta in record["outputs"].items():
        p = out / rel
        if not p.exists() or p.stat().st_size != meta["size"] or sha256(p) != meta["sha256"]:
            return False
    return True


@contextlib.contextmanager
def _heartbeat(name: str, log, every: float = 5.0):
    """A long stage shows progress: one 'still running' line every ``every`` seconds."""
    stop = threading.Event()
    t0 = time.perf_counter()

    def beat():
        while not stop.wait(every):
            log(f"{name:<22} running  {time.perf_counter() - t0:6.1f} s ...")

    th = threading.Thread(target=beat, daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()


def run_stages(stages: list[Stage], out: Path, manifest: dict, force: bool, log=print) -> None:
    mpath = out / "manifest.json"
    prov = None
    for st in stages:
        key, hashes = _key(st)
        rec = manifest["stages"].get(st.name)
        t0 = time.perf_counter()
        if not force and _fresh(rec, key, out):
            log(f"{st.name:<22} skipped  {time.perf_counter() - t0:6.2f} s")
            continue
        with _heartbeat(st.name, log):
            written = st.func()
        outputs = {}
        for p in written:
            rel = str(Path(p).resolve().relative_to(out.resolve()))
            outputs[rel] = {"sha256": sha256(p), "size": Path(p).stat().st_size}
        manifest["stages"][st.name] = {"key": key, "inputs": hashes, "outputs": outputs,
                                       "seconds": round(time.perf_counter() - t0, 3)}
        if prov is None:  # provenance of the run that last wrote anything
            prov = manifest["provenance"] = provenance()
        _write_manifest(mpath, manifest)
        log(f"{st.name:<22} ran      {time.perf_counter() - t0:6.2f} s")


def _write_manifest(path: Path, manifest: dict) -> None:
    artifacts = {}
    for name, rec in manifest["stages"].items():
        for rel, meta in rec["outputs"].items():
            artifacts[rel] = {**meta, "stage": name, "stage_inputs": rec["inputs"]}
    manifest["artifacts"] = dict(sorted(artifacts.items()))
    write_json(path, manifest)


def plan(cases: list[Case], out: Path) -> list[Stage]:
    stages = []
    for case in cases:
        stages += _case_stages(case, out)
    outs = [out / c.name / f for c in cases for f in ("gains.csv", "eigenvalues.csv", "consistency.csv",
                                                      "verification.csv", "metrics.csv", "formulations.csv",
                                                      "readings.csv")]
    return stages + _global_stages(cases, out, outs)


def run_all(cases_dir: Path, out: Path, force: bool = False, log=None) -> int:
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    # Validate every case before anything is written: a bad file leaves no half-written artifacts.
    cases = [load_case(p) for p in case_files(cases_dir)]
    if not cases:
        from .errors import InputError
        raise InputError(cases_dir, "<folder>", "no case*.toml files")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = _load_manifest(out / "manifest.json") or {"version": MANIFEST_VERSION, "stages": {}}
    manifest["version"] = MANIFEST_VERSION
    t0 = time.perf_counter()
    run_stages(plan(cases, out), out, manifest, force, log)
    log(f"{'total':<22}          {time.perf_counter() - t0:6.2f} s")
    return 0
