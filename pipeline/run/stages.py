"""Named, cached stages: ``make reproduce`` runs them as a graph of files.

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

1. validates every case (``pipeline.paper.cases.load_cases``: names, confinement of
   referenced files, physics, bounds on work) and refuses a case without
   published gains, since synthesis, audit and simulate compare with them;
2. takes an exclusive ``fcntl`` lock on ``<out>/.lock`` (a second run waits
   up to ``wait`` seconds with a message, then exits with :class:`LockBusy`);
3. removes the temporary files (and solve-memo folder) a killed run left behind, as
   its journal ``<out>/.lfc-temps`` names them (``artifacts.remove_stale_temps``);
4. loads the manifest; one that does not parse or has the wrong shape is moved
   aside to ``manifest.json.corrupt-<UTC time>`` and the run rebuilds;
5. checks every artifact's sha256 in the manifest against the file on disk and
   drops the record of the stage that wrote any missing or changed file, so
   that stage (and, through the changed file, its dependents) re-runs;
6. checks free disk space against the archives' estimated size (a dry run too).

Before the lock: ``LFC_SOLVE_MEMO_DIR``, when set, must name an existing folder outside
the output folder and the reference set (``check_memo_dir``), and a Dask address must
parse and answer (``infra.parallel.check_engine``); both are exit 4.

Every write of the run happens inside ``pipeline.infra.artifacts.confined(out)``.

Running (``run_stages``): the stages whose upstream stages are all fresh are
judged first, in plan order, and skipped here when fresh. The rest run in plan
order in this process, or, when they have independent branches and enough
expected work to pay for the process pool (the cost rule of ``infra.parallel``),
as a Dask graph on that pool: an edge from each stage to the stages that write
the files it needs (``StageSpec.writes``, checked when the stage has run), and
from the report to every case stage; the ready stage on the longest expected
path goes first (expected seconds: the folder's last run, else the committed
reference's). Every input a stage hashed must be what its producer recorded
(``check_inputs_current``), so a missing edge is caught, not silently stale.

Adding a stage: one ``StageSpec`` line in ``CASE_STAGES`` (per case) naming
the module, the function ``run(case, outdir) -> list[Path]``, the case-file
fields it reads, the files (in the case folder) it needs from earlier stages
and the files it writes that later stages need. The report depends on every
output of every case stage, whatever they are.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import hashlib
import json
import math
import os
import shutil
import stat
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from ..infra.provenance import provenance
from ..infra.artifacts import MEMO_PREFIX, confined, record_temp, remove_stale_temps, sha256
from ..paper.cases import CASE_KEYS, Case, case_files, first_step_window, load_cases, work_estimate  # noqa: F401 (case_files: CLI)
from ..paper.cases import canonical_json      # the canonical JSON of Case.fields, for the derived parts too
from ..infra.errors import InputError, LockBusy
from ..infra.paths import PACKAGE, REPO
from .codedeps import code_deps
from .manifest import MANIFEST_VERSION, load_manifest, manifest_problem, record_is_fresh, verify_artifacts, write_manifest

PKG = PACKAGE
ROOT = REPO
LOCK = ROOT / "requirements.lock"
REFERENCE = ROOT / "artifacts" / "reference"
LOCK_NAME = ".lock"

#: Modules a pool worker imports while it starts (the studies' heavy imports: numpy, scipy, clarabel),
#: named here, above the studies, because the pool (infra.parallel) must not know what it runs.
WARM_MODULES = ("pipeline.synthesis.integrated", "pipeline.synthesis.separated", "pipeline.studies.robustness",
                "pipeline.studies.sensitivity", "pipeline.studies.formulations", "pipeline.studies.feasible_set")

#: The report stage's module (its stage spec is built in ``plan``, not in CASE_STAGES).
REPORT_MODULE = "report.document"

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
    writes: tuple[str, ...] = ()            # files of the case folder that later stages need (checked)


#: Parts of a case-file field that a stage reads instead of the whole field (its key holds the part):
#: the robustness study judges the response to the first load step only, so an edit of a later step
#: does not rerun it (measured: 4-7 s of the 14 s a load-step edit cost).
DERIVED: dict[str, Callable[[Case], object]] = {"first_step_window": first_step_window}


CASE_STAGES: tuple[StageSpec, ...] = (
    StageSpec("synthesize", "synthesis.stage", "run", DESIGN_FIELDS,
              writes=("synthesis_gains.csv", "synthesis_designs.csv", "certificate_integrated.json",
                      "certificate_separated.json")),
    StageSpec("sweep", "studies.sweep", "run", DESIGN_FIELDS),
    StageSpec("audit", "verify.audit", "run_with_synthesis", DESIGN_FIELDS, ("synthesis_gains.csv",),
              writes=("gains.csv", "eigenvalues.csv")),
    StageSpec("readings", "verify.readings", "run", DESIGN_FIELDS, ("gains.csv",)),
    StageSpec("robustness", "studies.robustness", "run", DESIGN_FIELDS, ("gains.csv",), derived=("first_step_window",)),
    StageSpec("sensitivity_designs", "studies.sensitivity_designs", "run_designs", DESIGN_FIELDS,
              ("certificate_integrated.json",), writes=("sensitivity_designs.csv", "sensitivity_gains.csv")),
    StageSpec("sensitivity", "studies.sensitivity", "run", RESPONSE_FIELDS,
              ("sensitivity_designs.csv", "sensitivity_gains.csv")),
    StageSpec("simulate", "simulation.simulate", "run", RESPONSE_FIELDS, ("gains.csv",), raw_files=True,
              writes=("timeseries.mcap",)),
    StageSpec("tabulate", "simulation.metrics", "run", RESPONSE_FIELDS, ("timeseries.mcap",)),
    StageSpec("figures", "report.figures", "run", RESPONSE_FIELDS, ("timeseries.mcap", "eigenvalues.csv")),
    StageSpec("fronts_designs", "studies.fronts_designs", "run_designs", DESIGN_FIELDS,
              ("synthesis_gains.csv", "certificate_integrated.json", "certificate_separated.json"),
              writes=("fronts_designs.csv", "fronts_gains.csv")),
    StageSpec("fronts", "studies.fronts", "run", RESPONSE_FIELDS, ("fronts_designs.csv", "fronts_gains.csv")),
)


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
    deps: tuple[str, ...] | None = None   # stages that must finish first; None = every earlier stage
    writes: tuple[Path, ...] = ()  # outputs later stages need: a run that does not write them is a bug


def _call(module: str, func: str, *args) -> Callable[[], list[Path]]:
    """Import the stage's module only when it runs, so a run that skips is fast."""
    def run():
        import importlib
        return getattr(importlib.import_module(f"pipeline.{module}"), func)(*args)
    return run


def _params(case: Case, fields, derived=()) -> dict[str, str]:
    return ({f"{case.name}.{k}": case.fields.get(k, "absent") for k in fields}
            | {f"{case.name}.<{k}>": canonical_json(DERIVED[k](case)) for k in derived}
            | {f"{case.name}.<file>": case.path.name})


def _raw(case: Case) -> dict[str, str]:
    # keyed by file name, not path, so a copied or moved cases folder keeps its keys
    return {f"{case.name}.<bytes of {Path(p).name}>": sha256(p) for p in case.input_files}


def _producers(specs: tuple[StageSpec, ...]) -> dict[str, tuple[str, ...]]:
    """Per stage, the earlier stages that write the files it needs (``StageSpec.writes``): the
    edges of the stage graph. A need no earlier stage writes is a bug in ``CASE_STAGES``."""
    deps = {}
    for k, s in enumerate(specs):
        found = []
        for need in s.needs:
            src = [t.name for t in specs[:k] if need in t.writes]
            if not src:
                raise ValueError(f"stage {s.name!r} needs {need!r}, which no earlier stage of CASE_STAGES writes")
            found.append(src[-1])
        deps[s.name] = tuple(dict.fromkeys(found))
    return deps


def _case_stages(case: Case, out: Path) -> list[Stage]:
    d = out / case.name
    deps = _producers(CASE_STAGES)
    return [Stage(f"{case.name}/{s.name}", s.module, _call(s.module, s.func, case, d), [d / n for n in s.needs],
                  params=_params(case, s.fields, s.derived) | (_raw(case) if s.raw_files else {}),
                  deps=tuple(f"{case.name}/{t}" for t in deps[s.name]), writes=tuple(d / n for n in s.writes))
            for s in CASE_STAGES]


def plan(cases: list[Case], out: Path) -> list[Stage]:
    stages = []
    for case in cases:
        stages += _case_stages(case, out)
    params = {}
    for c in cases:
        params |= _params(c, CASE_KEYS)
    names = tuple(s.name for s in stages)
    report = Stage("report", REPORT_MODULE, _call(REPORT_MODULE, "run", cases, out), [], params=params,
                   after=names, deps=names)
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
    hashes = {_rel(p, out): hasher(p) if p.is_file() else "missing" for p in paths}
    hashes.update(code_inputs(stage.module, out, hasher))
    for k, v in stage.params.items():
        hashes[f"field:{k}"] = hashlib.sha256(v.encode()).hexdigest()
    for name in stage.after:                           # an upstream stage that never ran is part of the key
        if not (manifest or {}).get("stages", {}).get(name):
            hashes[f"stage:{name}"] = "missing"
    h = hashlib.sha256(stage.name.encode())
    for k in sorted(hashes):
        h.update(f"{k}={hashes[k]}\n".encode())
    return h.hexdigest(), hashes


def code_inputs(module: str, out: Path | None = None, hasher: Callable[[Path], str] = sha256) -> dict[str, str]:
    """The code part of a stage's key: the sha256 of the module's source, of every package module it
    can reach (``codedeps.code_deps``) and of the lock file, by their names in the manifest (``_rel``).
    ``compare.stale_stages`` reads a reference's records against this."""
    return {_rel(p, out): hasher(p) if p.is_file() else "missing" for p in [*code_deps(module), LOCK]}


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


# --------------------------------------------------------------------------- running

@contextlib.contextmanager
def _heartbeat(name: str, log, every: float = 5.0):
    """A long stage shows progress: one 'still running' line every ``every`` seconds."""
    with _beats({name: time.perf_counter()}, log, every):
        yield


def run_stages(stages: list[Stage], out: Path, manifest: dict, force: bool, log=print,
               dry_run: bool = False, hasher=None, forbid=()) -> list[str]:
    """Run (or, with ``dry_run``, only judge) the stages; returns the names that ran / would run.

    First, in plan order, every stage whose upstream stages are all fresh is judged here: a fresh
    one is skipped at once (a warm run never starts a process). What remains runs either in
    plan order in this process, or, when it is long enough and has independent branches
    (``_use_graph``), as the stage graph on the run's process pool (``_run_graph``).
    """
    hasher = hasher or _Hashes()
    if dry_run:
        return _judge(stages, out, manifest, force, log, hasher)
    todo = _pending(stages, out, manifest, force, log, hasher)
    if not todo:
        return []
    if _use_graph(todo, stages, manifest):
        ran = _run_graph(todo, stages, out, manifest, force, log, tuple(forbid))
    else:
        ran = _run_serial(todo, stages, out, manifest, force, log, hasher)
    check_inputs_current(manifest, [s.name for s in stages])
    return ran


def _judge(stages, out, manifest, force, log, hasher) -> list[str]:
    """Dry run: which stages would run (an upstream that would run makes its dependents run)."""
    ran, dirty = [], set()
    for st in stages:
        key, _ = _key(st, out, manifest, hasher)
        rec = manifest["stages"].get(st.name)
        upstream_dirty = any(Path(p) in dirty for p in st.inputs) or any(a in ran for a in st.after)
        if not force and not upstream_dirty and record_is_fresh(rec, key, out, hasher):
            log(f"{st.name:<22} skipped  {0.0:6.2f} s")
            continue
        ran.append(st.name)
        dirty |= {out / rel for rel in (rec or {}).get("outputs", {})}
        log(f"{st.name:<22} would run")
    return ran


def _deps(st: Stage, stages: list[Stage]) -> tuple[str, ...]:
    if st.deps is not None:
        return st.deps
    names = [s.name for s in stages]
    return tuple(names[:names.index(st.name)])


def _pending(stages, out, manifest, force, log, hasher) -> list[Stage]:
    """Skip (and log) each stage that is fresh and whose upstream stages were all skipped; the
    rest, in plan order. A stage downstream of one that runs is judged after that one ran."""
    todo, waiting = [], set()
    for st in stages:
        if force or waiting.intersection(_deps(st, stages)):
            todo.append(st)
            waiting.add(st.name)
            continue
        t0 = time.perf_counter()
        key, _ = _key(st, out, manifest, hasher)
        if record_is_fresh(manifest["stages"].get(st.name), key, out, hasher):
            log(f"{st.name:<22} skipped  {time.perf_counter() - t0:6.2f} s")
        else:
            todo.append(st)
            waiting.add(st.name)
    return todo


def _record(st: Stage, key: str, hashes: dict, written, out: Path, seconds: float) -> dict:
    outputs = {}
    for p in written:
        rel = str(Path(p).resolve().relative_to(out.resolve()))
        outputs[rel] = {"sha256": sha256(p), "size": Path(p).stat().st_size}
    missing = [str(p) for p in st.writes if str(Path(p).resolve().relative_to(out.resolve())) not in outputs]
    if missing:   # a dependent would read a stale copy: the stage graph is wrong (a bug, not input)
        raise RuntimeError(f"stage {st.name} did not write {', '.join(missing)}, which its StageSpec.writes declares")
    return {"key": key, "inputs": hashes, "outputs": outputs, "seconds": round(seconds, 3)}


def _commit(manifest: dict, name: str, rec: dict, mpath: Path, first: bool) -> None:
    manifest["stages"][name] = rec
    if first:                                        # provenance of the run that last wrote anything
        manifest["provenance"] = provenance()
    write_manifest(mpath, manifest)


def _run_serial(todo, stages, out, manifest, force, log, hasher) -> list[str]:
    ran = []
    for st in todo:
        key, hashes = _key(st, out, manifest, hasher)
        t0 = time.perf_counter()
        if not force and record_is_fresh(manifest["stages"].get(st.name), key, out, hasher):
            log(f"{st.name:<22} skipped  {time.perf_counter() - t0:6.2f} s")
            continue
        ran.append(st.name)
        if len(ran) == 1 and any(x.module.startswith("studies.") for x in todo):
            # the first stage that runs: if studies lie ahead, let the pool's workers start beside it
            from ..infra import parallel as runner
            runner.prestart(WARM_MODULES)
        with _heartbeat(st.name, log):
            written = st.func()
        _commit(manifest, st.name, _record(st, key, hashes, written, out, time.perf_counter() - t0),
                out / "manifest.json", first=len(ran) == 1)
        log(f"{st.name:<22} ran      {time.perf_counter() - t0:6.2f} s")
    return ran


# --------------------------------------------------------------------------- the stage graph

#: Assumed seconds of a stage with no recorded run (a cold run), for ``_use_graph``.
UNKNOWN_STAGE_S = 5.0


def _use_graph(todo: list[Stage], stages: list[Stage], manifest: dict) -> bool:
    """The stage graph goes to the process pool when the stages to run have two that do not
    depend on each other and their estimated serial time (each stage's last recorded seconds,
    ``UNKNOWN_STAGE_S`` if none) pays for the pool: the cost rule of ``infra.parallel``. A Dask
    address keeps the stages here (their files are written on this machine) and sends the
    studies' tasks to the cluster."""
    from ..infra import parallel as runner

    if runner.dask_address() or runner.in_worker() or runner.n_workers() <= 1 or len(todo) < 2:
        return False
    anc: dict[str, set[str]] = {}
    for st in stages:
        anc[st.name] = set()
        for d in _deps(st, stages):
            anc[st.name] |= {d} | anc.get(d, set())
    names = [s.name for s in todo]
    if all(b in anc[a] for i, a in enumerate(names) for b in names[:i]):
        return False                                 # a chain: nothing could run beside anything
    est = sum(_seconds(n, manifest) for n in names)
    return runner.worth_pool(est)


@functools.lru_cache(maxsize=1)
def _reference_seconds() -> dict[str, float]:
    try:
        stages = json.loads((REFERENCE / "manifest.json").read_text(encoding="utf-8"))["stages"]
        return {n: v for n, r in stages.items() if (v := _as_seconds(r)) is not None}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        return {}


def _as_seconds(rec) -> float | None:
    """A record's ``seconds`` when it is a finite number >= 0, else None: it only orders the graph,
    so a hand-edited ``"abc"`` or ``null`` is no reason to refuse the manifest."""
    v = rec.get("seconds") if isinstance(rec, dict) else None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        v = float(v)
    except OverflowError:
        return None
    return v if math.isfinite(v) and v >= 0 else None


def _seconds(name: str, manifest: dict) -> float:
    """A stage's expected seconds: its last run in this folder, else in the committed reference
    set, else ``UNKNOWN_STAGE_S``. Only for scheduling; no output depends on it."""
    v = _as_seconds(manifest["stages"].get(name) or {})
    if v is not None:
        return v
    return _reference_seconds().get(name, UNKNOWN_STAGE_S)


def _path_lengths(todo: list[Stage], stages: list[Stage], manifest: dict) -> dict[str, float]:
    """Per stage to run: its expected seconds plus the longest chain of dependents after it (the
    critical-path priority of list scheduling)."""
    names = {s.name for s in todo}
    below: dict[str, list[str]] = {n: [] for n in names}
    for st in todo:
        for d in _deps(st, stages):
            if d in names:
                below[d].append(st.name)
    out: dict[str, float] = {}
    for st in reversed(todo):                       # plan order is a topological order
        out[st.name] = _seconds(st.name, manifest) + max((out[c] for c in below[st.name]), default=0.0)
    return out


@dataclass(frozen=True)
class _Job:
    """What a pool worker needs to judge and run one stage (picklable)."""

    stage: Stage
    out: Path
    record: dict | None          # the stage's record in the manifest at the start of the run
    done: dict                   # records of its upstream stages that were skipped (fresh)
    force: bool
    forbid: tuple[Path, ...]
    memo_dir: str | None


def _execute(job: _Job, *upstream) -> tuple[str, dict, bool]:
    """Pool side: the stage's key (its upstream outputs are on disk by now), a skip when it is
    fresh, else the stage itself, confined to the output folder. Returns (name, record, ran)."""
    from ..lmi import clarabel_call
    from ..infra import parallel as runner

    t0 = time.perf_counter()
    runner.configure(progress=False)               # the run's heartbeat lines say what runs
    records = dict(job.done) | {name: rec for name, rec, _ in upstream}
    key, hashes = _key(job.stage, job.out, {"stages": records})
    if not job.force and record_is_fresh(job.record, key, job.out):
        return job.stage.name, job.record, False
    with confined(job.out, forbid=job.forbid, journal=True), clarabel_call.shared_memo(job.memo_dir):
        written = job.stage.func()
    return job.stage.name, _record(job.stage, key, hashes, written, job.out, time.perf_counter() - t0), True


def _run_graph(todo, stages, out, manifest, force, log, forbid) -> list[str]:
    """The stages to run as a Dask graph (edges ``_deps``) on the run's process pool, through
    Dask's local scheduler (``dask.multiprocessing.get``): every stage runs in a worker, its
    studies in-process there, two stages at a time on two workers. Measured (issue 9): a cold
    run's stages take 66 s one after another; the studies' own pool kept 1.5 of the 2 cores
    busy, the graph keeps both. The manifest is written here, after each stage, as before.
    Identical conic problems of different workers are solved once (``clarabel_call.shared_memo``), in a
    temporary folder of the run, or in the folder ``LFC_SOLVE_MEMO_DIR`` names (kept: its owner
    shares it with other processes, as the test session does with its end-to-end run)."""
    import tempfile

    from ..lmi import clarabel_call
    from ..infra import parallel as runner

    names = {s.name for s in todo}
    memo_dir, owned = os.environ.get(clarabel_call.MEMO_DIR_ENV) or None, False
    if memo_dir is None:
        try:
            memo_dir, owned = tempfile.mkdtemp(prefix=MEMO_PREFIX), True
            record_temp(f"dir:{Path(memo_dir).resolve()}")      # a killed run's folder goes next run
        except OSError:          # no writable temporary folder: every worker keeps its own memo only
            memo_dir = None
    dsk = {}
    for st in todo:
        deps = _deps(st, stages)
        done = {d: manifest["stages"][d] for d in deps if d not in names and d in manifest["stages"]}
        job = _Job(st, out, record=manifest["stages"].get(st.name), done=done, force=force, forbid=forbid,
                   memo_dir=memo_dir)
        dsk[st.name] = (_execute, job, *[d for d in deps if d in names])
    ran: list[str] = []
    started: dict[str, float] = {}

    def pretask(key, dsk, state):
        started[key] = time.perf_counter()

    def posttask(key, result, dsk, state, worker_id):
        name, rec, did_run = result
        seconds = time.perf_counter() - started.pop(key, time.perf_counter())
        if did_run:
            ran.append(name)
            _commit(manifest, name, rec, out / "manifest.json", first=len(ran) == 1)
        log(f"{name:<22} {'ran     ' if did_run else 'skipped '} {seconds:6.2f} s")

    try:
        with _beats(started, log):
            runner.run_graph(dsk, [s.name for s in todo], pretask=pretask, posttask=posttask,
                             priority=_path_lengths(todo, stages, manifest))
    finally:
        if owned:
            shutil.rmtree(memo_dir, ignore_errors=True)
    return ran


@contextlib.contextmanager
def _beats(started: dict, log, every: float = 5.0):
    """Every ``every`` seconds, one 'still running' line per stage of ``started`` (name -> start
    time; the graph adds and removes stages as they start and end)."""
    stop = threading.Event()

    def beat():
        while not stop.wait(every):
            now = time.perf_counter()
            for name, t0 in list(started.items()):
                log(f"{name:<22} running  {now - t0:6.1f} s ...")

    th = threading.Thread(target=beat, daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()


def check_inputs_current(manifest: dict, names) -> None:
    """Every input that the record of a stage of ``names`` (this run's plan) hashed and another
    stage wrote has that stage's recorded bytes: no stage read a stale copy of an upstream file
    (the graph's edges are right). RuntimeError (a bug) otherwise."""
    written = {f"out:{rel}": (name, meta["sha256"]) for name, rec in manifest["stages"].items()
               for rel, meta in rec["outputs"].items()}
    for name in names:
        rec = manifest["stages"].get(name)
        for rel, h in (rec or {}).get("inputs", {}).items():
            if rel in written and written[rel][1] != h:
                raise RuntimeError(f"stage {name} read {rel[4:]} with sha256 {h[:12]}..., but stage "
                                   f"{written[rel][0]} recorded {written[rel][1][:12]}...: stage order bug")


@contextlib.contextmanager
def run_lock(out: Path, wait: float = 0.0, log=print):
    """Hold an exclusive lock on the output folder; a busy lock waits ``wait`` s, then raises LockBusy.

    The lock file is opened without following a symlink and must be a regular file: a planted
    ``.lock -> /some/file`` would otherwise be truncated and overwritten with our pid."""
    path = out / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise InputError(path, "<lock>", "is a symlink: refused (the run's lock must be a regular file "
                                             "in the output folder; remove the link)") from None
        if err.errno == errno.EISDIR:
            raise InputError(path, "<lock>", "is a folder: refused (the run's lock must be a regular file "
                                             "in the output folder; remove it)") from None
        raise
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise InputError(path, "<lock>", "is not a regular file: refused (remove it)")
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


#: Longest name of one path component (bytes) on the file systems a run writes to (Linux NAME_MAX).
NAME_MAX = 255


def _check_out(out: Path) -> None:
    """``--out`` must name a folder this run may create or use; a refused name or path is an
    InputError (exit 2, README's table), not the environment's OSError it would become later (exit 4):
    a component over NAME_MAX bytes, a symlink loop, an existing non-folder (``--out README.md``,
    ``--out /dev/null``), a path through a file, and the committed reference set."""
    for part in out.parts:
        n = len(os.fsencode(part))
        if n > NAME_MAX:
            raise InputError(out, "--out", f"has a name of {n} bytes ({part[:24]}...): the limit is {NAME_MAX}")
    try:
        real = out.resolve()
    except (RuntimeError, OSError):          # a symlink loop: RuntimeError up to Python 3.12, OSError after
        raise InputError(out, "--out", "is a symlink loop") from None
    if out.is_symlink() and not out.exists():
        raise InputError(out, "--out", "is a symlink to nothing (or a loop): refused")
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out", "exists and is not a folder: refused (name a folder for the artifacts)")
    for anc in out.parents:
        if anc.exists() or anc.is_symlink():
            if not anc.is_dir():
                raise InputError(out, "--out", f"goes through {anc}, which is not a folder")
            break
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
    check_memo_dir(out)
    from ..infra import parallel as runner
    runner.check_engine()                           # a bad Dask address: one line now, not mid-run
    out.mkdir(parents=True, exist_ok=True)
    with run_lock(out, wait, log), confined(out, forbid=[out / "reference", REFERENCE], journal=not dry_run):
        if not dry_run:
            stale = remove_stale_temps(out, skip=[out / "reference"])
            if stale:
                log(f"removed {len(stale)} temporary file(s) left by an interrupted run")
        _check_disk(out, cases)
        manifest = load_manifest(out / "manifest.json", log) if not dry_run else _peek_manifest(out)
        hasher = _Hashes()
        verify_artifacts(manifest, out, log, hasher)
        stage_plan = plan(cases, out)
        if drop_foreign_records(manifest, [s.name for s in stage_plan], log) and not dry_run:
            write_manifest(out / "manifest.json", manifest)
        t0 = time.perf_counter()
        run_stages(stage_plan, out, manifest, force, log, dry_run=dry_run, hasher=hasher,
                   forbid=(out / "reference", REFERENCE))
        if not dry_run:
            remove_stale_temps(out, skip=[out / "reference"])    # none left: this closes the journal
        log(f"{'total':<22}          {time.perf_counter() - t0:6.2f} s")
    return 0


def drop_foreign_records(manifest: dict, stage_names: list[str], log=print) -> list[str]:
    """Drop the record of every stage that is not one of this run's (a case of an earlier run into
    the same folder): a run's manifest lists exactly what its own cases produced, so ``reference``
    cannot promote another run's files as part of this one (issue 30: a case1-only run into a folder
    with case2's artifacts kept case2's 45 records). The files stay on disk, unlisted."""
    foreign = sorted(set(manifest.get("stages", {})) - set(stage_names))
    for name in foreign:
        del manifest["stages"][name]
        log(f"{name:<22} dropped  (not a stage of this run's cases; its files stay, unlisted)")
    return foreign


def check_memo_dir(out: Path) -> None:
    """``LFC_SOLVE_MEMO_DIR``, when set, names an existing folder outside the output folder and the
    reference set (the run writes one .npz per conic problem there): else exit 4, naming the
    variable, before anything runs."""
    from ..lmi import clarabel_call

    raw = os.environ.get(clarabel_call.MEMO_DIR_ENV)
    if not raw:
        return
    var = f"{clarabel_call.MEMO_DIR_ENV}={raw!r}"
    try:
        d = Path(raw).resolve()
        ok = d.is_dir()
    except (OSError, ValueError, RuntimeError):
        ok = False
    if not ok:
        raise OSError(errno.ENOENT, f"{var} is not an existing folder (create it, or unset the variable)")
    for name, base in (("output folder", out), ("reference set", out / "reference"), ("reference set", REFERENCE)):
        b = Path(base).resolve()
        if d == b or b in d.parents:      # a folder above is fine: the memo writes only into itself
            raise OSError(errno.EINVAL, f"{var} overlaps the {name} {b}: the solve memo's files would mix "
                                        f"with the artifacts; name a folder outside it")


def _peek_manifest(out: Path) -> dict:
    """The manifest for a dry run: read, never moved aside."""
    try:
        m = json.loads((out / "manifest.json").read_bytes().decode("utf-8"))
        if manifest_problem(m) is None:
            return m
    except (OSError, ValueError, RecursionError):
        pass
    return {"version": MANIFEST_VERSION, "stages": {}}
