"""Atomic, confined artifact writing and provenance.

Every artifact is written to a temporary file in its destination folder and
renamed into place, so an interrupted run leaves the previous file intact.

Confinement: :func:`atomic_path` is the one place every artifact write goes
through (``write_*`` here, the MCAP writer in ``pipeline.simulation.archive``). Inside
:func:`confined` it refuses, with :class:`~pipeline.infra.errors.ConfinementError`,
any destination that resolves outside the output folder (``..``, an absolute
path, a symlinked folder pointing elsewhere) or into a forbidden sub-folder
(the committed ``reference/`` set), and any destination that is itself a
symlink. Outside ``confined`` (library use, unit tests) writes are unchecked.
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import shutil
import stat
import tempfile
from pathlib import Path

import pandas as pd

from . import schema
from .errors import ConfinementError


#: Marker in every temporary file's name (``.<dest name>.tmp-<token><suffix>``).
TEMP_MARK = ".tmp-"
#: The run's record of the temporary names it creates, in the output folder (``remove_stale_temps``).
TEMP_JOURNAL = ".lfc-temps"
#: A journal larger than this is not a journal this package wrote (a run writes ~30 kB): ignored.
JOURNAL_MAX_BYTES = 8_000_000
#: Prefix of the temporary solve-memo folders a run makes (``pipeline.run.stages``), recorded in the journal.
MEMO_PREFIX = "lfc-solves-"
#: Set in every pool worker to its parent's pid (``infra.parallel``): a worker renames nothing into
#: place once that parent is gone.
PARENT_ENV = "LFC_RUNNER_PARENT"

_root: Path | None = None
_forbidden: tuple[Path, ...] = ()
_journal: Path | None = None


class ParentGone(RuntimeError):
    """A pool worker whose run ended (killed): it must not put a file in place any more."""


def parent_alive() -> bool:
    """False in a pool worker whose parent run has ended (its pid no longer our parent)."""
    want = os.environ.get(PARENT_ENV, "")
    return not want.isdigit() or os.getppid() == int(want)


@contextlib.contextmanager
def confined(root: str | Path, forbid=(), journal: bool = False):
    """Within the block, every write must land inside ``root`` and outside each of ``forbid``.

    ``journal``: every temporary name is appended to ``root/TEMP_JOURNAL`` before the file is
    created, so the next run removes exactly what a killed run left, and nothing else."""
    global _root, _forbidden, _journal
    saved = _root, _forbidden, _journal
    _root = Path(root).resolve()
    _forbidden = tuple(Path(p).resolve() for p in forbid)
    _journal = _root / TEMP_JOURNAL if journal else None
    try:
        yield _root
    finally:
        _root, _forbidden, _journal = saved


def record_temp(entry: str) -> None:
    """Append one name to the active journal (no-op without one). One ``write`` of one short line
    on an O_APPEND descriptor: the pool's workers append to the same journal safely."""
    if _journal is None:
        return
    fd = os.open(_journal, os.O_WRONLY | os.O_APPEND | os.O_CREAT | os.O_NOFOLLOW, 0o644)
    try:
        os.write(fd, (entry + "\n").encode("utf-8", "surrogateescape"))
    finally:
        os.close(fd)


def check_write(dest: str | Path) -> Path:
    """``dest`` resolved, or :class:`ConfinementError` when the active confinement forbids it."""
    dest = Path(dest)
    if "\x00" in str(dest):
        raise ConfinementError(repr(str(dest)), _root, "NUL byte in path")
    if _root is None:
        return dest
    if dest.is_symlink():
        raise ConfinementError(dest, _root, "destination is a symlink")
    real = dest.resolve()
    if real != _root and _root not in real.parents:
        raise ConfinementError(dest, _root, "outside the output folder")
    for f in _forbidden:
        if real == f or f in real.parents:
            raise ConfinementError(dest, _root, f"inside {f.name}/, which only `python -m pipeline reference` writes")
    return real


def _journal_entries(path: Path) -> list[str]:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return []
    except OSError as err:
        if err.errno == errno.ELOOP:                 # a symlinked journal: not ours, never followed
            return []
        raise
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_size > JOURNAL_MAX_BYTES:
            return []
        return fh.read().decode("utf-8", "surrogateescape").splitlines()


def _is_temp_name(name: str) -> bool:
    return name.startswith(".") and TEMP_MARK in name


def remove_stale_temps(root: str | Path, skip=()) -> list[Path]:
    """Delete what a killed run left, as its journal (``TEMP_JOURNAL``) records it: temporary
    files of this package's naming inside ``root`` (not in ``skip``) and its temporary solve-memo
    folders; then start a new journal. Nothing that is not in the journal is touched, whatever
    its name. Call only while holding the run lock."""
    root = Path(root).resolve()
    skip = tuple(Path(p).resolve() for p in skip)
    removed = []
    journal = root / TEMP_JOURNAL
    for entry in dict.fromkeys(_journal_entries(journal)):
        if entry.startswith("dir:"):
            d = Path(entry[4:])
            tmp = Path(tempfile.gettempdir()).resolve()
            if d.is_absolute() and d.parent == tmp and d.name.startswith(MEMO_PREFIX) \
                    and d.is_dir() and not d.is_symlink():
                shutil.rmtree(d, ignore_errors=True)
                removed.append(d)
            continue
        rel = Path(entry)
        if rel.is_absolute() or ".." in rel.parts or not _is_temp_name(rel.name):
            continue
        p = root / rel
        try:
            real = p.parent.resolve() / p.name
        except (OSError, RuntimeError):
            continue
        if root not in real.parents or any(real == f or f in real.parents for f in skip):
            continue
        if p.is_symlink() or not p.is_file():
            continue
        p.unlink()
        removed.append(p)
    if journal.is_file() or journal.is_symlink():
        journal.unlink()
    return removed


@contextlib.contextmanager
def atomic_path(dest: str | Path, suffix: str = ""):
    """Yield a temporary path beside ``dest``; rename it onto ``dest`` on success."""
    dest = check_write(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = _new_temp(dest, suffix or ".tmp")
    try:
        yield Path(tmp)
        if not parent_alive():
            raise ParentGone(f"the run that started this worker has ended: {dest.name} not put in place")
        # mkstemp creates 0600; give the artifact the mode an ordinary file would get
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, dest)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _new_temp(dest: Path, suffix: str) -> str:
    """Create an empty temporary file beside ``dest``; its name is journalled before it exists, so a
    kill between the two leaves at worst a journal line with no file."""
    for _ in range(100):
        tmp = dest.parent / f".{dest.name}{TEMP_MARK}{secrets.token_hex(4)}{suffix}"
        if _journal is not None:
            record_temp(str(tmp.relative_to(_root)) if _root in tmp.parents else str(tmp))
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o600)
        except FileExistsError:
            continue
        os.close(fd)
        return str(tmp)
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(dest.parent))


def write_text(dest, text: str) -> Path:
    with atomic_path(dest) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(dest)


def write_bytes(dest, data: bytes) -> Path:
    with atomic_path(dest) as tmp:
        tmp.write_bytes(data)
    return Path(dest)


def write_json(dest, obj) -> Path:
    return write_text(dest, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def write_csv(dest, frame: pd.DataFrame) -> Path:
    """Write ``frame`` to ``dest`` after validating it against the schema of its file name
    (``pipeline.infra.schema``): a table, column or entry not documented there is a bug, refused with
    :class:`~pipeline.infra.schema.SchemaError`, so DATA.md cannot go stale."""
    schema.validate(schema.table_of(dest), frame)
    # repr-exact floats keep reruns byte-identical and lose no digits
    return write_text(dest, frame.to_csv(index=False, float_format="%.17g", lineterminator="\n"))


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


