"""The one parallel runner for every study: in-process, a reused local process pool, or Dask.

Studies call ``map_tasks(fn, tasks, desc=...)``: ``fn`` is a module-level function (picklable),
``tasks`` a list of arguments (one per call, each carrying its own seed when it draws random
numbers: seeds are per task, never per worker), and the results come back in task order, so a
study's rows are identical whatever executor ran them (``tests/infra/test_parallel.py`` checks this on a
``distributed.LocalCluster``).

Where the tasks run (``get_executor`` / ``map_tasks``), in this order:

1. ``executor=`` given: that executor, for every task.
2. Dask: ``configure(dask_address=...)`` or the environment variable ``DASK_SCHEDULER_ADDRESS``
   sends every task to that scheduler through ``distributed.Client(address).get_executor()``
   (one client per run, closed at exit). The user asked for the cluster, so no cost rule.
3. Inside a pool worker (a study inside a study): in-process, never a pool of pools.
4. Otherwise the cost rule. A single task, or ``workers`` = 1, runs in-process. Else the first
   task runs in-process and is timed (or the caller's ``cost_s`` per task is used), and the
   rest go to the local pool only when their estimated serial time exceeds ``POOL_COLD_S``
   (pool not yet started) or ``POOL_WARM_S`` (already running). Why those numbers: starting the
   pool costs about 3.5 s on this 2-core machine (spawned workers import numpy, scipy, pandas,
   clarabel; issue 9), so with 2 workers a pool only pays off for more than ~2 x 3.5 = 7 s of serial work;
   once it is running, dispatch costs about 1 ms per chunk.

The local pool is a ``ProcessPoolExecutor`` with the ``spawn`` context (no fork of a process
holding solver or BLAS threads), started lazily once per process and reused by every stage and
study, shut down at exit. ``workers`` defaults to ``os.cpu_count()``; set it with
``configure(workers=...)`` or ``LFC_WORKERS``. Tasks are sent in chunks of about
``CHUNK_TARGET_S`` of work (at least ``4 x workers`` chunks), so thousands of millisecond tasks do
not pay one round trip each.

BLAS threads: pinned to 1 in the main process (``configure`` / first ``map_tasks``) and in every
worker (the ``*_NUM_THREADS`` variables are set in ``os.environ`` before a worker is spawned, so a
worker's numpy starts single-threaded, and every chunk calls ``pin_blas`` through threadpoolctl,
which also covers Dask workers we did not start). Measured in issue 9: threaded OpenBLAS made the
run 1/0.88 slower, and a 30x30 expm took 6.5 ms threaded against 0.04 ms single-threaded.

The same pool runs the stage graph of ``make reproduce`` (``run_graph``: ``pipeline.run.stages``
hands it a Dask graph of stages, Dask's local scheduler walks it), so a stage that runs in a
worker runs its studies in-process there (rule 3) and the two workers each hold one stage.

Spawned workers import the caller's ``__main__`` module: a script that can reach the pool must
keep its work under ``if __name__ == "__main__":`` (the CLI and bench scripts do). Dask workers
must have this package installed (the tasks are module-level functions, pickled by reference).

Progress: a tqdm bar on stderr (count, rate, ETA) for any study of 2 or more tasks that lasts
more than ``PROGRESS_DELAY_S``; quiet when stderr is not a TTY, with ``LFC_PROGRESS=0`` or
``configure(progress=False)``.
"""
from __future__ import annotations

import atexit
import math
import os
import sys
import time
from concurrent.futures import Executor, as_completed
from typing import Callable, Iterable

#: Estimated serial seconds of the remaining tasks above which they go to the pool.
POOL_COLD_S = 10.0
POOL_WARM_S = 0.5
#: Work per chunk sent to a worker (s), from the first task's measured time.
CHUNK_TARGET_S = 0.05
PROGRESS_DELAY_S = 1.0
ENV_DASK = "DASK_SCHEDULER_ADDRESS"
ENV_WORKERS = "LFC_WORKERS"
ENV_PROGRESS = "LFC_PROGRESS"
_ENV_IN_WORKER = "LFC_RUNNER_WORKER"
#: The parent's pid in a worker (``artifacts.PARENT_ENV`` reads it; not imported from there, so
#: that this module, which every study imports, depends on no other module of the package).
ENV_PARENT = "LFC_RUNNER_PARENT"
BLAS_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
            "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")

_config: dict = {"dask_address": None, "workers": None, "progress": None}
_state: dict = {"pool": None, "pool_workers": 0, "client": None, "client_address": None,
                "pinned": False, "limiter": None}


# --------------------------------------------------------------------------- configuration


def configure(dask_address: str | None = None, workers: int | None = None,
              progress: bool | None = None) -> None:
    """Set the run's engine: a Dask scheduler address, the local pool size, the progress bar.

    ``None`` keeps the default (``DASK_SCHEDULER_ADDRESS``, ``LFC_WORKERS`` or the CPU count,
    ``LFC_PROGRESS`` or "stderr is a TTY"). Also pins BLAS to one thread in this process; call it
    before numpy is imported (the CLI does, first thing) and the environment variables do it too.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    _config.update(dask_address=dask_address, workers=workers, progress=progress)
    if workers is not None:
        _check_workers(workers, "--workers")
    n_workers()  # a bad LFC_WORKERS is reported here, once, not from inside a study
    pin_blas()


def max_workers() -> int:
    """The largest pool allowed: twice the CPUs this process may run on, at least 4. Why a bound:
    each worker is a process of ~60 MB that imports numpy, scipy and clarabel; measured, 30
    workers on 2 cores took 1.8 GB more and made a stage 3.5 times slower."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return max(4, 2 * cpus)


def _check_workers(value: int, what: str) -> int:
    if value < 1:
        raise ValueError(f"{what}: {value}: expected an integer >= 1")
    if value > max_workers():
        raise ValueError(f"{what}: {value} workers is over the limit of {max_workers()} workers (twice the CPUs "
                         f"available to this process); more only adds processes that compete for the same cores")
    return value


#: URL schemes of a Dask scheduler address (``distributed.comm``): tcp and tls; inproc:// names a
#: scheduler inside this very process, which a command line run never has.
DASK_SCHEMES = ("tcp", "tls")
#: Seconds to reach the scheduler before the run gives up (exit 4): not distributed's 30 s timeout
#: plus the ~60 s a half-made Client spends in __del__.
DASK_CONNECT_S = 3.0


def parse_dask_address(address: str) -> tuple[str, str, int]:
    """(scheme, host, port) of ``[tcp://|tls://]HOST:PORT``, or ValueError saying what is wrong."""
    raw = address
    a = address.strip()
    if not a:
        raise ValueError(f"{raw!r} is blank: expected HOST:PORT or tcp://HOST:PORT")
    scheme, sep, rest = a.partition("://")
    if not sep:
        scheme, rest = "tcp", a
    if scheme not in DASK_SCHEMES:
        raise ValueError(f"{raw!r}: scheme {scheme}:// is not a Dask scheduler's (expected "
                         f"{' or '.join(s + '://' for s in DASK_SCHEMES)}HOST:PORT)")
    host, sep, port = rest.rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536 or "/" in rest:
        raise ValueError(f"{raw!r}: expected HOST:PORT or {scheme}://HOST:PORT with a port 1-65535")
    return scheme, host, int(port)


def check_engine() -> None:
    """Before a run: a Dask address, when one is set, parses and its scheduler answers within
    ``DASK_CONNECT_S``; else ConnectionError (an OSError: exit 4) naming where it came from."""
    address = dask_address()
    if address is None:
        return
    where = "--dask" if _config["dask_address"] else ENV_DASK
    try:
        _, host, port = parse_dask_address(address)
    except ValueError as err:
        raise ConnectionError(f"{where}: {err}") from None
    import socket

    try:
        socket.create_connection((host, port), timeout=DASK_CONNECT_S).close()
    except (OSError, UnicodeError, ValueError) as err:    # UnicodeError: a host name IDNA cannot encode
        raise ConnectionError(f"{where}={address!r}: no Dask scheduler answers at {host}:{port} "
                              f"({getattr(err, 'strerror', None) or err})") from None


def dask_address() -> str | None:
    """The scheduler address asked for, or None. An empty variable is unset; a blank one is kept,
    so ``check_engine`` refuses it instead of running locally unasked."""
    return _config["dask_address"] or os.environ.get(ENV_DASK) or None


def n_workers() -> int:
    """Local pool size: ``configure(workers=)``, else ``LFC_WORKERS``, else the CPU count."""
    if _config["workers"] is not None:
        return _config["workers"]
    env = os.environ.get(ENV_WORKERS, "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            value = 0
        if value < 1:
            raise ValueError(f"{ENV_WORKERS}={env!r}: expected an integer >= 1")
        return _check_workers(value, f"{ENV_WORKERS}={env!r}")
    return os.cpu_count() or 1


def pin_blas() -> None:
    """One BLAS/OpenMP thread in this process: env vars (for libraries not yet loaded and for
    processes spawned from here) and threadpoolctl (for those already loaded). Idempotent."""
    for var in BLAS_ENV:
        os.environ[var] = "1"
    if _state["pinned"]:
        return
    from threadpoolctl import threadpool_limits

    # The limiter applies on construction and restores only on __exit__: keep it for the run.
    _state["limiter"] = threadpool_limits(limits=1)
    _state["pinned"] = True


# --------------------------------------------------------------------------- executors


PR_SET_PDEATHSIG = 1
#: How often a worker's watchdog looks for its parent (s).
WATCHDOG_S = 0.5


def _worker_init(parent: int, pdeathsig: bool = True) -> None:
    """A worker dies with the run that started it: a killed run (kill -9) must not leave workers
    that go on writing into its output folder without the lock (measured before: 3 of them,
    > 90 s, 12 files). Linux: the kernel's parent-death signal (prctl), asked for only when the
    pool was started by the main thread (the signal follows the thread that spawned us); and on
    every system a watchdog thread on the parent's pid. ``artifacts.atomic_path`` also puts no
    file in place once the parent is gone (``artifacts.PARENT_ENV``)."""
    import signal
    import threading

    os.environ[_ENV_IN_WORKER] = "1"
    os.environ[ENV_PARENT] = str(parent)
    if pdeathsig and sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass                                   # the watchdog below still ends us
    if os.getppid() != parent:                     # the parent died before prctl took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(WATCHDOG_S)
            if os.getppid() != parent:
                os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, name="lfc-parent-watchdog", daemon=True).start()
    pin_blas()


def local_pool(workers: int | None = None) -> Executor:
    """The run's process pool (spawn context), started on first use and reused; resized only
    when a different size is asked for explicitly."""
    w = n_workers() if workers is None else workers
    pool = _state["pool"]
    if pool is not None and _state["pool_workers"] == w:
        return pool
    if pool is not None:
        pool.shutdown(wait=True)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    import threading

    pin_blas()  # sets the env vars the spawned workers inherit before they import numpy
    main = threading.current_thread() is threading.main_thread()
    _state["pool"] = ProcessPoolExecutor(max_workers=w, mp_context=mp.get_context("spawn"),
                                         initializer=_worker_init, initargs=(os.getpid(), main))
    _state["pool_workers"] = w
    return _state["pool"]




def _warm(modules: tuple[str, ...]) -> int:
    import importlib

    for m in modules:
        importlib.import_module(m)
    return os.getpid()


def prestart(warm_modules: tuple[str, ...] = ()) -> None:
    """Start the local pool now, in the background, so its workers spawn and import while the
    main process works, each importing ``warm_modules`` (a run that will reach a study calls
    this before its first stage, naming the studies' modules).

    Why: starting the pool costs ~3.5 s (spawn + imports) and the cost rule keeps a study
    in-process unless the pool is running or the study is long; started early, the start
    overlaps with the synthesis stage and every later study finds a warm pool. No-op with
    Dask, with one worker, or inside a worker."""
    if dask_address() or in_worker() or n_workers() <= 1:
        return
    if _state["pool"] is not None:
        return
    pool = local_pool()
    for _ in range(_state["pool_workers"]):
        pool.submit(_warm, tuple(warm_modules))


def dask_executor(address: str) -> Executor:
    """``distributed.Client(address).get_executor()``, one client per address per run."""
    if _state["client"] is None or _state["client_address"] != address:
        _close_client()
        from distributed import Client

        _state["client"] = Client(address, set_as_default=False)
        _state["client_address"] = address
    return _state["client"].get_executor()


def _close_client() -> None:
    client = _state["client"]
    _state["client"] = _state["client_address"] = None
    if client is not None:
        client.close()


def shutdown() -> None:
    """Stop the local pool and close the Dask client (registered atexit; safe to call twice)."""
    pool = _state["pool"]
    _state["pool"], _state["pool_workers"] = None, 0
    if pool is not None:
        pool.shutdown(wait=True, cancel_futures=True)
    _close_client()


atexit.register(shutdown)


def abandon_pool() -> None:
    """Stop the local pool now, killing the tasks its workers are running. For a stage graph that
    failed: the other stage still running would otherwise hold the exit until it finished
    (measured: an error after 1.6 s, the process exit after 21 s beside a 20 s stage). A killed
    stage leaves only complete files (every write is a rename) and temporary files that the next
    run removes; its manifest record is not written, so it reruns."""
    pool = _state["pool"]
    _state["pool"], _state["pool_workers"] = None, 0
    if pool is None:
        return
    for proc in list(getattr(pool, "_processes", {}).values()):
        if proc.is_alive():
            proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def in_worker() -> bool:
    """True inside a worker of the local pool (a stage or a study's task runs there)."""
    return os.environ.get(_ENV_IN_WORKER) == "1"


def worth_pool(total_s: float) -> bool:
    """The cost rule: ``total_s`` serial seconds pay for the local pool (started or not)."""
    return total_s > (POOL_WARM_S if _state["pool"] is not None else POOL_COLD_S)


def run_graph(dsk: dict, keys: list, pretask=None, posttask=None, priority: dict | None = None) -> list:
    """A Dask task graph (``{key: (func, *args)}``, a key among the args stands for its result)
    on the local pool, by Dask's local scheduler (``dask.multiprocessing.get``: cloudpickle for
    the tasks, at most one task per worker at a time). ``pretask(key, dsk, state)`` and
    ``posttask(key, result, dsk, state, worker_id)`` run in this process, before a task is
    submitted and after it returns (``dask.local.get_async`` callbacks). ``priority``: of the
    ready tasks the one with the largest value is submitted first (the caller's estimate of the
    longest path through the task; Dask's own order knows no durations and started the short
    stages first: measured 61 s against 34 s expected). An exception in a task is raised here."""
    import dask.multiprocessing

    def order_ready(state):
        if priority:
            state["ready"].sort(key=lambda k: priority.get(k, 0.0))    # get_async pops the last

    def post(key, result, dsk, state, worker_id):
        if posttask:
            posttask(key, result, dsk, state, worker_id)
        order_ready(state)                 # runs after Dask queued the newly ready tasks

    callbacks = [(None, lambda dsk, state: order_ready(state), pretask, post, None)]
    try:
        return dask.multiprocessing.get(dsk, keys, pool=local_pool(), chunksize=1, optimize_graph=False,
                                        callbacks=callbacks)
    except BaseException:
        abandon_pool()            # one task failed (or Ctrl-C): the others' results are not wanted
        raise


def get_executor(n_tasks: int | None = None, cost_s: float | None = None) -> Executor | None:
    """The executor for ``n_tasks`` tasks of ``cost_s`` serial seconds each, or None for
    in-process (the rule is in the module docstring). Without ``cost_s`` the local pool is
    chosen only if it is already running; ``map_tasks`` measures the first task instead."""
    address = dask_address()
    if address:
        return dask_executor(address)
    if in_worker() or (n_tasks is not None and n_tasks <= 1):
        return None
    if n_workers() <= 1:
        return None
    if cost_s is None:
        return _state["pool"]            # the pool only if it is already running
    if worth_pool(cost_s * (n_tasks if n_tasks is not None else 1)):
        return local_pool()
    return None


# --------------------------------------------------------------------------- mapping


def _run_chunk(fn: Callable, chunk: list) -> list:
    """Worker side: one chunk of tasks, BLAS pinned first (covers workers we did not start)."""
    pin_blas()
    return [fn(t) for t in chunk]


def _progress(n: int, desc: str):
    enabled = _config["progress"]
    if enabled is None:
        enabled = os.environ.get(ENV_PROGRESS, "").strip() not in ("0", "false", "no") and sys.stderr.isatty()
    from tqdm import tqdm

    return tqdm(total=n, desc=desc or "tasks", file=sys.stderr, unit="task", delay=PROGRESS_DELAY_S,
                disable=not enabled or n < 2, dynamic_ncols=True, leave=False)


def _chunks(n: int, cost_s: float | None, workers: int) -> list[range]:
    """Consecutive task ranges of about CHUNK_TARGET_S each, at least 4 per worker when possible."""
    per = 1 if not cost_s or cost_s <= 0 else max(1, int(CHUNK_TARGET_S / cost_s))
    per = max(1, min(per, math.ceil(n / (4 * max(1, workers)))))
    return [range(i, min(i + per, n)) for i in range(0, n, per)]


def _on_executor(ex: Executor, fn: Callable, tasks: list, cost_s: float | None, bar) -> list:
    workers = max(1, _state["pool_workers"] if ex is _state["pool"] else n_workers())
    ranges = _chunks(len(tasks), cost_s, workers)
    futures = {ex.submit(_run_chunk, fn, [tasks[i] for i in r]): r for r in ranges}
    out: list = [None] * len(tasks)
    try:
        for fut in as_completed(futures):
            r = futures[fut]
            out[r.start:r.stop] = fut.result()
            bar.update(len(r))
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    return out


def map_tasks(fn: Callable, tasks: Iterable, *, desc: str = "", executor: Executor | None = None,
              cost_s: float | None = None) -> list:
    """``[fn(t) for t in tasks]``, in task order, wherever the rule of the module docstring says.

    ``cost_s``: the caller's estimate of one task's serial time (s); without it the first task
    is run in-process and timed. An exception in a task is raised here (the other chunks are
    cancelled).
    """
    tasks = list(tasks)
    pin_blas()
    with _progress(len(tasks), desc) as bar:
        if executor is not None:
            return _on_executor(executor, fn, tasks, cost_s, bar)
        ex = get_executor(len(tasks), cost_s)
        if ex is not None:
            return _on_executor(ex, fn, tasks, cost_s, bar)
        if not tasks:
            return []
        results = []
        if cost_s is None and len(tasks) > 1:
            t0 = time.perf_counter()
            results.append(fn(tasks[0]))
            bar.update(1)
            cost_s = time.perf_counter() - t0
            rest = tasks[1:]
            ex = get_executor(len(rest), cost_s) if len(rest) > 1 else None
            if ex is not None:
                return results + _on_executor(ex, fn, rest, cost_s, bar)
        else:
            rest = tasks
        for t in rest:
            results.append(fn(t))
            bar.update(1)
        return results
