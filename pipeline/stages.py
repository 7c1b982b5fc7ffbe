"""Named, cached stages: ``make reproduce`` runs them in order.

A stage is a thin function from files to files. It declares what it reads:
the case-file fields (``StageSpec.fields``, like DVC's per-stage params), the
files earlier stages wrote, and the source of the code it runs (found from the
package's import graph); its cache key is the sha256 of all of those plus the
lock file. A field enters the key as the canonical JSON of its *parsed* value
(``Case.fields``), so comments never change a key and an edit re-runs only the
stages that read the edited field; ``system`` and ``published`` enter as the
parsed content of the file they name. ``simulate`` also hashes the raw bytes of
the input files, because the archive attaches them verbatim. A stage that
reads only part of a field keys on that part (``StageSpec.derived``,
``DERIVED``): the robustness study reads the first load step and its window,
so an edit of a later step does not rerun it.

A stage whose key and outputs match the manifest's record is skipped. The
manifest is rewritten atomically after every stage, so a run killed at any
point leaves a manifest that describes exactly the files on disk.

Before any stage runs, :func:`run_all`:

1. validates every case (``pipeline.cases.load_cases``: names, confinement of
   referenced files, physics, bounds on work) and refuses a case without
   published gains, since synthesis, audit and simulate compare with them;
2. takes an exclusive ``fcntl`` lock on ``<out>/.lock`` (a second run waits
   up to ``wait`` seconds with a message, then exits with :class:`LockBusy`);
3. removes temporary files a killed run left behind;
4. loads the manifest; one that does not parse or has the wrong shape is moved
   aside to ``manifest.json.corrupt-<UTC time>`` and the run rebuilds;
5. checks every artifact's sha256 in the manifest against the file on disk and
   drops the record of the stage that wrote any missing or changed file, so
   that stage (and, through the changed file, its dependents) re-runs;
6. checks free disk space against the archives' estimated size.

Every write of the run happens inside ``pipeline.artifacts.confined(out)``.

Adding a stage: one ``StageSpec`` line in ``CASE_STAGES`` (per case) naming
the module, the function ``run(case, outdir) -> list[Path]``, the case-file
fields it reads and the files (in the case folder) it needs from earlier
stages. The report depends on every output of every case stage, whatever they are.
"""
from __future__ import annotations

import ast
import contextlib
import errno
import fcntl
import functools
import hashlib
import json
import os
import re
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from .artifacts import confined, provenance, remove_stale_temps, sha256, write_json
from .cases import CASE_KEYS, Case, case_files, first_step_window, load_cases, work_estimate  # noqa: F401 (case_files: CLI)
from .cases import _canonical      # the canonical JSON of Case.fields, for the derived parts too
from .errors import InputError, LockBusy

PKG = Path(__file__).resolve().parent
ROOT = PKG.parent
LOCK = ROOT / "requirements.lock"
REFERENCE = ROOT / "artifacts" / "reference"
MANIFEST_VERSION = 1
LOCK_NAME = ".lock"

#: Case-file fields the design stages read; the response stages also read the load schedule.
DESIGN_FIELDS = ("name", "system", "published", "theorem", "synthesis", "regions")
RESPONSE_FIELDS = DESIGN_FIELDS + ("simulation", "disturbance")


@dataclass(frozen=True)
class StageSpec:
    """One per-case stage: ``pipeline.<module>.<func>(case, outdir)`` into ``<out>/<case>/``."""

    name: str
    module: str
    func: str
    fields: tuple[str, ...]                 # case-file fields it reads (its cache key's params)
    needs: tuple[str, ...] = ()             # files in the case folder written by earlier stages
    raw_files: bool = False                 # also key on the input files' bytes (copied into an artifact)
    derived: tuple[str, ...] = ()           # names of DERIVED: parts of a field, for a stage that reads no more


#: Parts of a case-file field that a stage reads instead of the whole field (its key holds the part):
#: the robustness study judges the response to the first load step only, so an edit of a later step
#: does not rerun it (measured: 4-7 s of the 14 s a load-step edit cost).
DERIVED: dict[str, Callable[[Case], object]] = {"first_step_window": first_step_window}


CASE_STAGES: tuple[StageSpec, ...] = (
    StageSpec("synthesize", "synthesis", "run", DESIGN_FIELDS),
    StageSpec("sweep", "synthesis", "run_sweep", DESIGN_FIELDS),
    StageSpec("audit", "audit", "run_with_synthesis", DESIGN_FIELDS, ("synthesis_gains.csv",)),
    StageSpec("readings", "readings", "run", DESIGN_FIELDS, ("gains.csv",)),
    StageSpec("robustness", "studies.robustness", "run", DESIGN_FIELDS, ("gains.csv",), derived=("first_step_window",)),
    StageSpec("sensitivity_designs", "studies.sensitivity_designs", "run_designs", DESIGN_FIELDS),
    StageSpec("sensitivity", "studies.sensitivity", "run", RESPONSE_FIELDS,
              ("sensitivity_designs.csv", "sensitivity_gains.csv")),
    StageSpec("simulate", "simulate", "run", RESPONSE_FIELDS, ("gains.csv",), raw_files=True),
    StageSpec("tabulate", "metrics", "run", RESPONSE_FIELDS, ("timeseries.mcap",)),
    StageSpec("figures", "figures", "run", RESPONSE_FIELDS, ("timeseries.mcap", "eigenvalues.csv")),
)


# --------------------------------------------------------------------------- code dependencies

def _source(module: str) -> Path | None:
    """``"cases"`` -> pipeline/cases.py, ``"studies.runner"`` -> pipeline/studies/runner.py (or a package's __init__)."""
    base = PKG.joinpath(*module.split("."))
    for p in (base.with_suffix(".py"), base / "__init__.py"):
        if p.is_file():
            return p
    return None


def _local_imports(module: str) -> set[str]:
    src = _source(module)
    return set(_imports_of(module, str(src), src.stat().st_mtime_ns)) if src else set()


@functools.lru_cache(maxsize=None)
def _imports_of(module: str, src: str, mtime_ns: int) -> frozenset[str]:
    """Package modules ``module`` imports (dotted, relative to ``pipeline``). Parsing is most of a
    skipped run's time (13 stages x their modules), so once per file version."""
    tree = ast.parse(Path(src).read_text())
    is_pkg = src.endswith("__init__.py")
    here = module.split(".") if is_pkg else module.split(".")[:-1]     # the module's own package
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)] if node.level > 1 else list(here)
                if node.level - 1 > len(here):
                    continue
            elif node.module and node.module.split(".")[0] == "pipeline":
                base = []
                node_module = node.module.split(".", 1)[1] if "." in node.module else ""
                out.update(_candidates(base, node_module, node.names))
                continue
            else:
                continue
            out.update(_candidates(base, node.module or "", node.names))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("pipeline."):
                    out.add(a.name.split(".", 1)[1])
    return frozenset(m for m in out if m != module and _source(m) is not None)


def _candidates(base: list[str], mod: str, names) -> set[str]:
    prefix = ".".join(base + ([mod] if mod else []))
    found = {prefix} if prefix else set()
    # ``from . import x`` / ``from .studies import runner``: the names may be modules themselves
    found |= {f"{prefix}.{a.name}" if prefix else a.name for a in names}
    return found


def code_deps(module: str) -> list[Path]:
    """The module's source and every package module it imports, transitively."""
    seen, todo = set(), [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_local_imports(m) - seen)
    return sorted(p for p in map(_source, seen) if p is not None)


# --------------------------------------------------------------------------- stages

@dataclass
class Stage:
    name: str                      # e.g. "case2/simulate"
    module: str                    # pipeline module holding the function (for code deps)
    func: Callable[[], list[Path]]
    inputs: list[Path]             # data inputs: upstream artifacts (and raw input files, when hashed)
    outputs: list[Path] = field(default_factory=list)   # filled from what func returns
    params: dict[str, str] = field(default_factory=dict)  # "<case>.<field>" -> canonical parsed value
    after: tuple[str, ...] = ()    # stages whose recorded outputs are all inputs of this one


def _call(module: str, func: str, *args) -> Callable[[], list[Path]]:
    """Import the stage's module only when it runs, so a run that skips is fast."""
    def run():
        import importlib
        return getattr(importlib.import_module(f"pipeline.{module}"), func)(*args)
    return run


def _params(case: Case, fields, derived=()) -> dict[str, str]:
    return ({f"{case.name}.{k}": case.fields.get(k, "absent") for k in fields}
            | {f"{case.name}.<{k}>": _canonical(DERIVED[k](case)) for k in derived}
            | {f"{case.name}.<file>": case.path.name})


def _raw(case: Case) -> dict[str, str]:
    # keyed by file name, not path, so a copied or moved cases folder keeps its keys
    return {f"{case.name}.<bytes of {Path(p).name}>": sha256(p) for p in case.input_files}


def _case_stages(case: Case, out: Path) -> list[Stage]:
    d = out / case.name
    return [Stage(f"{case.name}/{s.name}", s.module, _call(s.module, s.func, case, d), [d / n for n in s.needs],
                  params=_params(case, s.fields, s.derived) | (_raw(case) if s.raw_files else {}))
            for s in CASE_STAGES]


def plan(cases: list[Case], out: Path) -> list[Stage]:
    stages = []
    for case in cases:
        stages += _case_stages(case, out)
    params = {}
    for c in cases:
        params |= _params(c, CASE_KEYS)
    report = Stage("report", "report", _call("report", "run", cases, out), [], params=params,
                   after=tuple(s.name for s in stages))
    return stages + [report]


class _Hashes:
    """sha256 per file, memoised on (size, mtime) for one run: the start-up check and the keys share it."""

    def __init__(self):
        self._memo = {}

    def __call__(self, p: Path) -> str:
        st = p.stat()
        k = (str(p), st.st_size, st.st_mtime_ns)
        if k not in self._memo:
            self._memo[k] = sha256(p)
        return self._memo[k]


def _key(stage: Stage, out: Path | None = None, manifest: dict | None = None,
         hasher: Callable[[Path], str] = sha256) -> tuple[str, dict[str, str]]:
    paths = list(stage.inputs)
    for name in stage.after:
        rec = (manifest or {}).get("stages", {}).get(name)
        paths += [out / rel for rel in sorted(rec["outputs"])] if rec else []
    hashes = {}
    for p in [*paths, *code_deps(stage.module), LOCK]:
        hashes[_rel(p, out)] = hasher(p) if p.is_file() else "missing"
    for k, v in stage.params.items():
        hashes[f"field:{k}"] = hashlib.sha256(v.encode()).hexdigest()
    for name in stage.after:                           # an upstream stage that never ran is part of the key
        if not (manifest or {}).get("stages", {}).get(name):
            hashes[f"stage:{name}"] = "missing"
    h = hashlib.sha256(stage.name.encode())
    for k in sorted(hashes):
        h.update(f"{k}={hashes[k]}\n".encode())
    return h.hexdigest(), hashes


def _rel(p: Path, out: Path | None = None) -> str:
    """A stable name for a key: relative to the output folder or the checkout, so moving either keeps keys."""
    p = Path(p).resolve()
    for base, tag in ((out, "out:"), (ROOT, "")):
        if base is not None:
            try:
                return tag + str(p.relative_to(Path(base).resolve()))
            except ValueError:
                pass
    return str(p)


# --------------------------------------------------------------------------- manifest

_HEX64 = re.compile(r"[0-9a-f]{64}")


def _shape_problem(m) -> str | None:
    """Why ``m`` is not a manifest this version can trust, or None."""
    if not isinstance(m, dict):
        return f"top level is {type(m).__name__}, not an object"
    if m.get("version") != MANIFEST_VERSION:
        return f"version {m.get('version')!r}, expected {MANIFEST_VERSION}"
    stages = m.get("stages")
    if not isinstance(stages, dict):
        return "no 'stages' object"
    for name, rec in stages.items():
        if not isinstance(rec, dict) or not isinstance(rec.get("key"), str) \
                or not isinstance(rec.get("outputs"), dict) or not isinstance(rec.get("inputs", {}), dict):
            return f"stage {name!r}: record needs key, inputs, outputs"
        for rel, meta in rec["outputs"].items():
            if not isinstance(rel, str) or Path(rel).is_absolute() or ".." in Path(rel).parts:
                return f"stage {name!r}: output path {rel!r} is not inside the output folder"
            if not isinstance(meta, dict) or not isinstance(meta.get("sha256"), str) \
                    or not _HEX64.fullmatch(meta["sha256"]) or type(meta.get("size")) is not int:
                return f"stage {name!r}: output {rel!r} needs sha256 and size"
    if not isinstance(m.get("artifacts", {}), dict):
        return "'artifacts' is not an object"
    for rel, meta in m.get("artifacts", {}).items():
        if not isinstance(meta, dict) or not isinstance(meta.get("sha256"), str) \
                or not isinstance(meta.get("stage"), str):
            return f"artifact {rel!r} needs sha256 and stage"
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            return f"artifact path {rel!r} is not inside the output folder"
    return None


def load_manifest(path: Path, log=print) -> dict:
    """The manifest at ``path``, or a new one; a corrupt one is moved aside (never deleted)."""
    empty = {"version": MANIFEST_VERSION, "stages": {}}
    if not path.exists():
        return empty
    try:
        m = json.loads(path.read_bytes().decode("utf-8"))
        problem = _shape_problem(m)
    except (ValueError, RecursionError) as err:        # JSON and UTF-8 errors are ValueErrors
        problem = f"does not parse ({type(err).__name__}: {str(err)[:80]})"
    if problem is None:
        return m
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    aside = path.with_name(f"{path.name}.corrupt-{stamp}")
    os.replace(path, aside)
    log(f"manifest.json: {problem}; moved aside to {aside.name}, every stage reruns")
    return empty


def verify_artifacts(manifest: dict, out: Path, log=print, hasher=sha256) -> list[str]:
    """Drop the record of every stage whose manifest artifact is missing or changed on disk.

    Checks both the per-artifact table and each stage's own output list, so
    a manifest edited in one place and not the other is caught too.
    """
    bad: dict[str, str] = {}
    claimed = [(rel, meta.get("stage"), meta) for rel, meta in manifest.get("artifacts", {}).items()]
    claimed += [(rel, name, meta) for name, rec in manifest["stages"].items() for rel, meta in rec["outputs"].items()]
    for rel, stage, meta in claimed:
        if stage in bad or stage not in manifest["stages"]:
            continue
        p = out / rel
        if not p.is_file():
            bad[stage] = f"{rel} is missing"
        elif p.stat().st_size != meta.get("size", p.stat().st_size) or hasher(p) != meta["sha256"]:
            bad[stage] = f"{rel} differs from its sha256 in the manifest"
    for stage, why in bad.items():
        del manifest["stages"][stage]
        log(f"{stage:<22} stale    ({why}): reruns")
    return sorted(bad)


def _fresh(record: dict | None, key: str, out: Path, hasher=sha256) -> bool:
    if not record or record.get("key") != key:
        return False
    for rel, meta in record["outputs"].items():
        p = out / rel
        if not p.is_file() or p.stat().st_size != meta["size"] or hasher(p) != meta["sha256"]:
            return False
    return True


def _write_manifest(path: Path, manifest: dict) -> None:
    artifacts = {}
    for name, rec in manifest["stages"].items():
        for rel, meta in rec["outputs"].items():
            artifacts[rel] = {**meta, "stage": name, "stage_inputs": rec["inputs"]}
    manifest["artifacts"] = dict(sorted(artifacts.items()))
    write_json(path, manifest)


# --------------------------------------------------------------------------- running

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


def run_stages(stages: list[Stage], out: Path, manifest: dict, force: bool, log=print,
               dry_run: bool = False, hasher=None) -> list[str]:
    """Run (or, with ``dry_run``, only judge) each stage in order; returns the names that ran / would run."""
    mpath = out / "manifest.json"
    prov = None
    hasher = hasher or _Hashes()
    ran = []
    dirty: set[Path] = set()        # dry run: outputs of stages that would run (their new bytes are unknown)
    for st in stages:
        key, hashes = _key(st, out, manifest, hasher)
        rec = manifest["stages"].get(st.name)
        t0 = time.perf_counter()
        upstream_dirty = dry_run and (any(Path(p) in dirty for p in st.inputs) or any(a in ran for a in st.after))
        if not force and not upstream_dirty and _fresh(rec, key, out, hasher):
            log(f"{st.name:<22} skipped  {time.perf_counter() - t0:6.2f} s")
            continue
        ran.append(st.name)
        if not dry_run and len(ran) == 1 and any(x.module.startswith("studies.") for x in stages):
            # the first stage that runs: if studies lie ahead, let the pool's workers start beside it
            from .studies import runner
            runner.prestart()
        if dry_run:
            dirty |= {out / rel for rel in (rec or {}).get("outputs", {})}
            log(f"{st.name:<22} would run")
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
    return ran


@contextlib.contextmanager
def run_lock(out: Path, wait: float = 0.0, log=print):
    """Hold an exclusive lock on the output folder; a busy lock waits ``wait`` s, then raises LockBusy."""
    path = out / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait
        told = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
                if time.monotonic() >= deadline:
                    raise LockBusy(errno.EWOULDBLOCK, f"another run (pid {holder}) holds the lock on {out}; "
                                                      f"wait for it or pass --wait SECONDS", str(path)) from None
                if not told:
                    log(f"waiting up to {wait:g} s for the lock on {out} (held by pid {holder}) ...")
                    told = True
                time.sleep(0.2)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)                                 # closing releases the flock


def _check_out(out: Path) -> None:
    real = out.resolve()
    if real == REFERENCE.resolve() or REFERENCE.resolve() in real.parents:
        raise InputError(out, "--out", "is the committed reference set; only `python -m pipeline reference` "
                                       "writes there")


def _check_disk(out: Path, cases: list[Case]) -> None:
    need = sum(work_estimate(c.horizon, c.dt, c.system.n_areas)["archive_bytes"] for c in cases) + 50e6
    free = shutil.disk_usage(out).free
    if free < need:
        raise OSError(errno.ENOSPC, f"{free / 1e6:.0f} MB free in {out}, the run needs about "
                                    f"{need / 1e6:.0f} MB (archives estimated from horizon / dt)", str(out))


def prepare(cases_dir: Path) -> list[Case]:
    """Every case, validated, ready to run: nothing has been written yet."""
    cases = load_cases(cases_dir)
    if not cases:
        raise InputError(cases_dir, "<folder>", "no case*.toml files")
    for c in cases:
        if c.published is None:
            raise InputError(c.path, "published", "missing: reproduce compares every design with the published "
                                                  "gains (synthesis, audit and simulate read them); add "
                                                  "published = \"<file>.toml\", or use `check` alone")
    return cases


def run_all(cases_dir: Path, out: Path, force: bool = False, log=None, wait: float = 0.0,
            dry_run: bool = False) -> int:
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    cases = prepare(Path(cases_dir))
    out = Path(out)
    _check_out(out)
    out.mkdir(parents=True, exist_ok=True)
    with run_lock(out, wait, log), confined(out, forbid=[out / "reference", REFERENCE]):
        if not dry_run:
            stale = remove_stale_temps(out, skip=[out / "reference"])
            if stale:
                log(f"removed {len(stale)} temporary file(s) left by an interrupted run")
            _check_disk(out, cases)
        manifest = load_manifest(out / "manifest.json", log) if not dry_run else _peek_manifest(out)
        hasher = _Hashes()
        verify_artifacts(manifest, out, log, hasher)
        t0 = time.perf_counter()
        run_stages(plan(cases, out), out, manifest, force, log, dry_run=dry_run, hasher=hasher)
        log(f"{'total':<22}          {time.perf_counter() - t0:6.2f} s")
    return 0


def _peek_manifest(out: Path) -> dict:
    """The manifest for a dry run: read, never moved aside."""
    try:
        m = json.loads((out / "manifest.json").read_bytes().decode("utf-8"))
        if _shape_problem(m) is None:
            return m
    except (OSError, ValueError, RecursionError):
        pass
    return {"version": MANIFEST_VERSION, "stages": {}}
