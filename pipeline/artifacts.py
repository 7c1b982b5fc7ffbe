"""Atomic, confined artifact writing and provenance.

Every artifact is written to a temporary file in its destination folder and
renamed into place, so an interrupted run leaves the previous file intact.

Confinement: :func:`atomic_path` is the one place every artifact write goes
through (``write_*`` here, the MCAP writer in ``pipeline.archive``). Inside
:func:`confined` it refuses, with :class:`~pipeline.errors.ConfinementError`,
any destination that resolves outside the output folder (``..``, an absolute
path, a symlinked folder pointing elsewhere) or into a forbidden sub-folder
(the committed ``reference/`` set), and any destination that is itself a
symlink. Outside ``confined`` (library use, unit tests) writes are unchecked.
"""
from __future__ import annotations

import contextlib
import hashlib
import re
import json
import os
import platform
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

import pandas as pd

from . import schema
from .errors import ConfinementError

PACKAGES = ("numpy", "scipy", "cvxpy", "clarabel", "mcap", "matplotlib", "pandas", "control")


#: Marker in every temporary file's name, so a killed run's leftovers can be found (``remove_stale_temps``).
TEMP_MARK = ".tmp-"
# The pre-marker pattern (``.<name>.<8 chars><suffix>``) is also recognised as stale.
_OLD_TEMP = re.compile(r"^\..+\.[A-Za-z0-9_]{8}(\.tmp|\.mcap)$")

_root: Path | None = None
_forbidden: tuple[Path, ...] = ()


@contextlib.contextmanager
def confined(root: str | Path, forbid=()):
    """Within the block, every write must land inside ``root`` and outside each of ``forbid``."""
    global _root, _forbidden
    saved = _root, _forbidden
    _root = Path(root).resolve()
    _forbidden = tuple(Path(p).resolve() for p in forbid)
    try:
        yield _root
    finally:
        _root, _forbidden = saved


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


def remove_stale_temps(root: str | Path, skip=()) -> list[Path]:
    """Delete temporary files a killed run left under ``root`` (call only while holding the run lock)."""
    removed = []
    skip = {Path(p).resolve() for p in skip}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if Path(dirpath, d).resolve() not in skip]
        for name in filenames:
            if name.startswith(".") and (TEMP_MARK in name or _OLD_TEMP.match(name)):
                p = Path(dirpath, name)
                p.unlink()
                removed.append(p)
    return removed


@contextlib.contextmanager
def atomic_path(dest: str | Path, suffix: str = ""):
    """Yield a temporary path beside ``dest``; rename it onto ``dest`` on success."""
    dest = check_write(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}{TEMP_MARK}", suffix=suffix or ".tmp", dir=dest.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp creates 0600; give the artifact the mode an ordinary file would get
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, dest)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(dest, text: str) -> Path:
    with atomic_path(dest) as tmp:
        tmp.write_text(text)
    return Path(dest)


def write_bytes(dest, data: bytes) -> Path:
    with atomic_path(dest) as tmp:
        tmp.write_bytes(data)
    return Path(dest)


def write_json(dest, obj) -> Path:
    return write_text(dest, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


def write_csv(dest, frame: pd.DataFrame) -> Path:
    """Write ``frame`` to ``dest`` after validating it against the schema of its file name
    (``pipeline.schema``): a table, column or entry not documented there is a bug, refused with
    :class:`~pipeline.schema.SchemaError`, so DATA.md cannot go stale."""
    schema.validate(schema.table_of(dest), frame)
    # repr-exact floats keep reruns byte-identical and lose no digits
    return write_text(dest, frame.to_csv(index=False, float_format="%.17g", lineterminator="\n"))


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _git(*args: str) -> str | None:
    try:
        root = Path(__file__).resolve().parents[1]
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def provenance() -> dict:
    """Python, package and solver versions, git commit and dirtiness, OS."""
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "python": sys.version.split()[0],
        "packages": versions,
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "os": platform.platform(),
        "machine": platform.machine(),
    }
