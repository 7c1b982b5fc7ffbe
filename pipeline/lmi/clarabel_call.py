"""The Clarabel call: status words, the panic fallback, the solve memo (in-process and shared by the
processes of a run) and ``solve_conic`` (Clarabel's conventions: ``sdp``'s module docstring)."""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


#: Clarabel status -> the cvxpy status string the rest of the project speaks (as cvxpy 1.9's
#: clarabel interface maps them, so that both backends report the same words).
STATUS = {"Solved": "optimal", "PrimalInfeasible": "infeasible", "DualInfeasible": "unbounded",
          "AlmostSolved": "optimal_inaccurate", "AlmostPrimalInfeasible": "infeasible_inaccurate",
          "AlmostDualInfeasible": "unbounded_inaccurate", "MaxIterations": "user_limit", "MaxTime": "user_limit",
          "NumericalError": "solver_error", "InsufficientProgress": "solver_error", "Unsolved": "solver_error"}

#: Merge method tried when Clarabel panics with its default clique merge (clarabel 0.11.1,
#: ``clique_graph.rs`` index out of bounds on rings of 4, 6, 7, 8, 10, 15, 20 areas, measured).
FALLBACK_MERGE = "parent_child"


def is_panic(err: BaseException) -> bool:
    """A Rust panic surfaced by pyo3 (``pyo3_runtime.PanicException``, a BaseException)."""
    return type(err).__name__ == "PanicException"


@dataclass
class ConicResult:
    status: str
    x: np.ndarray | None
    iterations: int | None
    solver_time: float          # wall time of Clarabel's own setup + solve (s)
    solve_time: float           # Clarabel's reported solve time (s)
    message: str = ""


def _settings(opts: dict):
    import clarabel

    s = clarabel.DefaultSettings()
    s.verbose = False
    for k, v in opts.items():
        setattr(s, k, v)
    return s


#: The file that holds fd 2 during a solve, created once per process and emptied before each use
#: (a TemporaryFile per solve cost about 0.15 ms of a 4 ms solve's overhead: profile, issue 9).
_HOLD = {"file": None, "pid": None, "busy": False}


@contextlib.contextmanager
def _stderr_held():
    """Hold what is written to file descriptor 2 (Rust's panic hook writes there, with a
    backtrace when RUST_BACKTRACE is set); ``held.release()`` writes it out, else it is dropped."""
    class Held:
        def __init__(self):
            self.keep = False

        def release(self):
            self.keep = True

    own = None
    if _HOLD["busy"]:                   # nested use: a file of its own
        own = tempfile.TemporaryFile()
        f = own
    else:
        if _HOLD["file"] is None or _HOLD["pid"] != os.getpid():
            _HOLD["file"], _HOLD["pid"] = tempfile.TemporaryFile(), os.getpid()
        f = _HOLD["file"]
        _HOLD["busy"] = True
    fd = f.fileno()
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    sys.stderr.flush()
    saved = os.dup(2)
    os.dup2(fd, 2)
    held = Held()
    try:
        yield held
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        if own is None:
            _HOLD["busy"] = False
        if held.keep:
            os.lseek(fd, 0, os.SEEK_SET)
            chunks = []
            while True:
                b = os.read(fd, 65536)
                if not b:
                    break
                chunks.append(b)
            if chunks:
                os.write(2, b"".join(chunks))
        if own is not None:
            own.close()


def run_with_fallback(call, opts: dict):
    """call(opts) -> result; on a Rust panic retry once with ``FALLBACK_MERGE``.

    Returns (result or None, opts used, one-line message). Only the panic is caught
    (KeyboardInterrupt and SystemExit pass through); the panic's own stderr output is
    dropped (the message says what happened in one line), any other output is kept.
    """
    msg = ""
    for attempt in (opts, dict(opts, chordal_decomposition_merge_method=FALLBACK_MERGE)):
        try:
            with _stderr_held() as held:
                try:
                    out = call(attempt)
                except BaseException as err:  # noqa: BLE001 - pyo3 panics are BaseException
                    if not is_panic(err):
                        held.release()
                    raise
                held.release()
            return out, attempt, msg
        except BaseException as err:      # noqa: BLE001 - pyo3 panics are BaseException
            if not is_panic(err):
                raise
            line = (str(err).splitlines() or ["panic"])[0]
            msg = (f"clarabel panicked ({line}) with merge method "
                   f"{attempt.get('chordal_decomposition_merge_method', 'default')}")
            if attempt.get("chordal_decomposition_merge_method") == FALLBACK_MERGE:
                break
    return None, attempt, msg


#: In-process memo of solves: the same (P, q, A, b, cones, settings), byte for byte, is solved once
#: per process. Why: a cold reproduce solved 402 conic problems directly, 79 of them repeats of an
#: earlier one (the decoupled pilot and the design of each formulation recur in synthesize, the
#: sweep, the feasible set and the sensitivity grid's centre; measured, issue 9). Clarabel is
#: deterministic (tests/lmi/test_sdp.py: bit-identical points), so a repeat returns what its solve
#: would return. ``LFC_SOLVE_MEMO=0`` turns it off (the benchmarks that time solves do).
MEMO_MAX = 4096
_MEMO: dict = {}
MEMO_STATS = {"hits": 0, "misses": 0}


def _memo_key(P, q, A, b, cones, opts) -> str:
    import hashlib

    h = hashlib.sha256()
    for M in (P, A):
        M = sp.csc_matrix(M)
        h.update(repr(M.shape).encode())
        for arr in (M.indptr, M.indices, M.data):
            h.update(np.ascontiguousarray(arr).tobytes())
    for arr in (q, b):
        h.update(np.ascontiguousarray(np.asarray(arr, dtype=float)).tobytes())
    h.update(repr([repr(c) for c in cones]).encode())
    h.update(repr(sorted(opts.items())).encode())
    return h.hexdigest()


#: Folder shared by the processes of one run (``shared_memo``): a solve of one worker answers the
#: same problem in another. Why: the stage graph runs synthesize, the sweep and the sensitivity
#: grid in different workers, and they share the decoupled pilots and designs (measured: 157 of 845
#: solve calls of a cold run are repeats, most across stages).
_SHARED: dict = {"dir": None}
#: A run uses this folder instead of a temporary one of its own, and keeps it (``stages``): for a
#: caller that shares one memo between processes, as the test session does with its end-to-end run.
MEMO_DIR_ENV = "LFC_SOLVE_MEMO_DIR"


@contextlib.contextmanager
def shared_memo(folder: str | None):
    """Within the block, the memo also reads and writes ``folder`` (one .npz per problem, written
    atomically: two workers that solve the same problem write the same bytes). A damaged entry is a
    miss, moved aside and said once (``_shared_get``)."""
    saved = _SHARED["dir"]
    _SHARED["dir"] = folder
    try:
        yield
    finally:
        _SHARED["dir"] = saved


#: Statuses an entry may hold (what ``_solve_conic`` returns).
_STATUSES = frozenset(STATUS.values())
#: Folders whose damaged entry this process has reported (``_set_aside``): one line per run's folder.
_DAMAGE_SAID: set = set()


def _entry(z, n: int) -> ConicResult:
    """The result an entry holds, or ValueError when it is not one ``_shared_put`` writes for a problem
    of ``n`` variables (a damaged file can still unzip: a wrong point must never be an answer)."""
    def scalar(name, kind):
        a = z[name]
        if a.shape != () or a.dtype.kind not in kind:
            raise ValueError(f"{name}: {a.dtype} of shape {a.shape}")
        return a[()]

    status, has_x = str(scalar("status", "U")), bool(scalar("has_x", "b"))
    if status not in _STATUSES:
        raise ValueError(f"unknown status {status!r}")
    x = np.array(z["x"]) if has_x else None
    if x is not None and (x.dtype != np.float64 or x.shape != (n,)):
        raise ValueError(f"point of {x.dtype} and shape {x.shape} for {n} variables")
    return ConicResult(status, x, int(scalar("iterations", "iu")), 0.0, float(scalar("solve_time", "f")),
                       str(scalar("message", "U")))


def _shared_get(key: str, n: int) -> ConicResult | None:
    """The entry of ``key`` in the run's folder (a problem of ``n`` variables), or None. A missing or
    unreadable file is a miss; a damaged one (truncated, empty, garbled: it does not load as an entry)
    is a miss too, moved aside to ``<key>.npz.corrupt-<UTC time>-<pid>`` (never deleted) so that the
    solve writes a good one, and said once per folder and process (``_set_aside``)."""
    folder = _SHARED["dir"]
    if folder is None:
        return None
    path = os.path.join(folder, key + ".npz")
    try:
        fh = open(path, "rb")
    except OSError:
        return None
    with fh:
        try:
            with np.load(fh, allow_pickle=False) as z:
                return _entry(z, n)
        except OSError:
            return None                     # a read error: the disk's, not the entry's
        except MemoryError:
            raise
        except Exception as err:            # noqa: BLE001 - EOFError, BadZipFile, ValueError, KeyError, zlib.error ...
            _set_aside(path, os.fstat(fh.fileno()), err)
            return None


def _set_aside(path: str, st: os.stat_result, err: BaseException) -> None:
    """Move the damaged entry ``path`` (the file ``st`` describes) aside, unless another worker has
    already done so or replaced it with a good one, and say so on stderr once per folder and process."""
    folder, name = os.path.split(path)
    try:
        now = os.stat(path)
        if (now.st_dev, now.st_ino) != (st.st_dev, st.st_ino):
            return                          # replaced meanwhile (a worker solved it): not ours to move
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        for k in range(100):
            aside = f"{name}.corrupt-{stamp}-{os.getpid()}" + (f"-{k}" if k else "")
            if not os.path.exists(os.path.join(folder, aside)):
                break
        os.rename(path, os.path.join(folder, aside))
        done = f"moved aside to {aside}"
    except FileNotFoundError:
        return                              # another worker moved it first, and says so
    except OSError as oserr:
        done = f"could not move it aside ({oserr.strerror or oserr})"
    if folder in _DAMAGE_SAID:
        return
    _DAMAGE_SAID.add(folder)
    why = " ".join(f"{type(err).__name__}: {err}".split())[:120]
    print(f"solve memo: {name} in {folder} is damaged ({why}); {done}, solved again "
          f"(further damaged entries of this folder are moved aside without a notice)", file=sys.stderr, flush=True)


def _shared_put(key: str, res: ConicResult) -> None:
    folder = _SHARED["dir"]
    if folder is None:
        return
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".npz")
    with os.fdopen(fd, "wb") as fh:
        np.savez(fh, status=res.status, has_x=res.x is not None,
                 x=res.x if res.x is not None else np.zeros(0), iterations=res.iterations or 0,
                 solve_time=res.solve_time, message=res.message)
    os.replace(tmp, os.path.join(folder, key + ".npz"))


#: Clarabel's linear solver for every solve of the process (``faer`` by default, ``qdldl`` the other
#: direct one): a numerical path of its own, like another BLAS core type, for the spread study
#: (bench/spread.py) and the cross-path test. In the memo key, so paths never share answers.
DIRECT_SOLVE_ENV = "LFC_DIRECT_SOLVE_METHOD"


def solve_conic(P, q, A, b, cones, opts: dict) -> ConicResult:
    """Clarabel on (P, q, A, b, cones), panics caught and retried (``run_with_fallback``); a repeat
    of an earlier problem of this process (or of the run, ``shared_memo``) is answered from the memo."""
    method = os.environ.get(DIRECT_SOLVE_ENV, "").strip()
    if method:
        opts = dict(opts, direct_solve_method=method)
    memo = os.environ.get("LFC_SOLVE_MEMO", "1") != "0"
    if memo:
        key = _memo_key(P, q, A, b, cones, opts)
        hit = _MEMO.get(key) or _shared_get(key, np.size(q))
        if hit is not None:
            MEMO_STATS["hits"] += 1
            _MEMO.setdefault(key, hit)
            return ConicResult(hit.status, None if hit.x is None else hit.x.copy(), hit.iterations,
                               0.0, hit.solve_time, hit.message)
        MEMO_STATS["misses"] += 1
    res = _solve_conic(P, q, A, b, cones, opts)
    if memo:
        if len(_MEMO) >= MEMO_MAX:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = ConicResult(res.status, None if res.x is None else res.x.copy(), res.iterations,
                                 res.solver_time, res.solve_time, res.message)
        _shared_put(key, res)
    return res


def _solve_conic(P, q, A, b, cones, opts: dict) -> ConicResult:
    import clarabel

    def call(o):
        t0 = time.perf_counter()
        solver = clarabel.DefaultSolver(P, q, A, b, cones, _settings(o))
        r = solver.solve()
        return r, time.perf_counter() - t0

    t0 = time.perf_counter()
    res, used, msg = run_with_fallback(call, opts)
    wall = time.perf_counter() - t0      # every Clarabel call, a panicked one included
    if res is None:
        return ConicResult("solver_error", None, None, wall, float("nan"), msg)
    r, _ = res
    status = STATUS.get(str(r.status), "solver_error")
    x = np.asarray(r.x, dtype=float) if status in ("optimal", "optimal_inaccurate") else None
    if msg:
        msg += f"; retried with {FALLBACK_MERGE}: {r.status}"
    return ConicResult(status, x, int(r.iterations), wall, float(r.solve_time), msg)
