"""Regenerated artifacts against the committed reference set, by decoded value.

The reference set (``artifacts/reference/``) mirrors a run's output folder:
every file the run wrote is copied (:func:`write_reference`, generic: a new
table or figure is picked up without a code change), except MCAP archives of
``ARCHIVE_COPY_LIMIT`` bytes or more, dotfiles and moved-aside manifests; every
archive is also reduced to a digest. :func:`compare_dirs` judges each
reference file by its kind, with tolerances from the one reviewed file
``artifacts/reference/tolerances.toml`` (section = file stem, else the stem's
first ``_`` token, else the suffix, else ``[default]``):

- ``.csv``: key columns (text, integers, booleans) exactly, float columns
  within ``atol + rtol * |reference|`` (a section's ``columns`` per column; in
  a tidy table, ``by`` names the column that says what a row holds and
  ``rows`` gives each of its values a tolerance);
- ``.json`` (certificates): every leaf by its path; numbers within tolerance
  (``keys``: per top-level key), text and booleans exactly, keys matching an
  ``ignore`` glob skipped;
- ``.svg`` with ``via = "png"`` and a PNG twin: readable SVG, its geometry
  compared through the PNG (``compare_svg_via_png``);
- ``.md``, ``.html``, ``.svg`` (findings, report, DATA.md, SVG figures):
  everything between ``<!-- volatile -->`` and ``<!-- /volatile -->`` (on
  their own lines around a block, or inline around a number) is masked; the text with its numbers cut out must match exactly and each
  number within tolerance (SVG element ids, which hash content, are
  renumbered first);
- ``.png``: same size; at most ``max_fraction`` of the pixels may differ by
  more than ``channel_threshold`` (0-255, any channel) from every pixel of
  the other image within one pixel (a sub-pixel curve move is explained, a
  drawn line is not), and the mean of that difference is at most
  ``max_mean_difference`` (a figure darkened everywhere);
- archives: the digest decoded from the MCAP itself: per topic the sample
  count, per numeric signal and per window of ``window`` samples the min,
  max, mean and ``rough``, the sum of |second difference| (``signals``: per
  signal tolerances). A change of s
  to one sample adds (s, -2s, s) to the second differences, which on a
  smooth response (v'' dt^2 per sample) moves ``rough`` by about 4s, far past the
  tolerance; a window holding a load step (a jump J in d, or a kink) hides a
  change much smaller than J. ``tests/run/test_compare.py`` measures the share
  of single-sample 10 % changes caught;
- ``manifest.json``: the same artifacts, written by the same stages;
- anything else: the same bytes.

Every file the reference's (or the fresh run's) manifest lists must exist on
both sides, and an unreadable file on either side is a mismatch, never a pass
or a crash. ``format_report`` prints a per-file summary first, then the
detail, capped; ``write_mismatch_list`` writes every row.
"""
from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import shutil
import socket
import stat
import tempfile
from pathlib import Path

import pandas as pd

from ..infra.artifacts import confined, remove_stale_temps, write_bytes, write_text
from ..infra.errors import InputError, LockBusy
from ..infra.paths import REPO
from ..infra.provenance import provenance
from .comparators import (compare_digest, compare_json, compare_png, compare_svg_via_png, compare_table,
                          compare_text, digest_archive)
from .tolerance import TOLERANCES, Collect, FileStats, Mismatch, load_tolerances, note, section

ARCHIVE = "timeseries.mcap"
DIGEST = "timeseries_digest.json"
ROOT_TOLERANCES = REPO / "artifacts" / "reference" / TOLERANCES
#: Archives smaller than this are copied into the reference set beside their digest (issue 10: < 2 MB).
ARCHIVE_COPY_LIMIT = 2_000_000
TEXT_SUFFIXES = {".md", ".html", ".svg", ".txt"}
MAX_ROWS_PER_FILE = 20
#: Detail rows printed by ``make compare`` after the summary (the full list goes to a file).
MAX_ROWS_PRINTED = 200


# --------------------------------------------------------------------------- folders


def _skip_in_reference(rel: Path) -> bool:
    return rel.name in (TOLERANCES, "manifest.json") or rel.name == DIGEST or rel.suffix == ".mcap"


def compare_file(fpath: Path, rpath: Path, rel: str, tol: dict) -> list[Mismatch]:
    sec = dict(section(tol, rpath.name))
    sec.setdefault("equivalent", tol.get("equivalent", []))
    suffix = rpath.suffix.lower()
    if suffix == ".png":
        return compare_png(fpath, rpath, rel, sec)
    if suffix == ".svg" and sec.get("via") == "png" and rpath.with_suffix(".png").exists():
        return compare_svg_via_png(fpath, rel)
    if suffix in (".csv", ".json") or suffix in TEXT_SUFFIXES:
        try:
            ref = _parse(rpath, suffix)
        except (ValueError, UnicodeDecodeError, RecursionError, pd.errors.ParserError,
                pd.errors.EmptyDataError) as err:
            note(1, math.inf, "reference file")
            return [Mismatch(rel, "reference file", "readable", "", f"{type(err).__name__}", "readable")]
        try:
            fresh = _parse(fpath, suffix)
        except (ValueError, UnicodeDecodeError, RecursionError, pd.errors.ParserError,
                pd.errors.EmptyDataError) as err:
            note(1, math.inf, "file")
            return [Mismatch(rel, "file", "readable", f"{type(err).__name__}", "readable", "readable")]
        if suffix == ".csv":
            return compare_table(fresh, ref, rel, sec)
        if suffix == ".json":
            return compare_json(fresh, ref, rel, sec)
        return compare_text(fresh, ref, rel, sec)
    same = fpath.read_bytes() == rpath.read_bytes()
    note(1, 0.0 if same else math.inf, "bytes")
    return [] if same else [Mismatch(rel, "file", "bytes", "differ", "reference", "equal")]


def _parse(path: Path, suffix: str):
    if suffix == ".csv":
        return pd.read_csv(path)
    if suffix == ".json":
        return json.loads(path.read_bytes().decode("utf-8"))
    return path.read_bytes().decode("utf-8")


def _manifest_artifacts(path: Path) -> dict | None:
    """``artifacts`` of a manifest: {relative path: record}; None when it is missing or unreadable."""
    try:
        m = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    a = m.get("artifacts") if isinstance(m, dict) else None
    if not isinstance(a, dict):
        return None
    return {rel: rec for rel, rec in a.items() if isinstance(rel, str) and isinstance(rec, dict)
            and not Path(rel).is_absolute() and ".." not in Path(rel).parts}


def required_files(*manifests: dict | None) -> set[str]:
    """The reference files that the artifacts listed in these manifests stand for: every listed
    file except archives, a digest beside every archive, and the manifest itself."""
    need = {"manifest.json"}
    for arts in manifests:
        for rel in arts or {}:
            p = Path(rel)
            if p.suffix == ".mcap":
                need.add(str(p.parent / DIGEST))
            elif not any(part.startswith(".") for part in p.parts) and ".corrupt-" not in p.name:
                need.add(rel)
    return need


def compare_dirs(fresh: Path, reference: Path, stats: dict | None = None) -> list[Mismatch]:
    """Every reference file (tables, certificates, text, figures, archive digests) against the fresh
    artifacts, and every file the reference's or the fresh run's manifest lists: a listed file the
    reference lacks is a mismatch, so a deleted reference file cannot pass. Every mismatch is
    returned (``format_report`` caps what is printed). ``stats``: filled with a ``FileStats`` per file."""
    fresh, reference = Path(fresh), Path(reference)
    tol = load_tolerances(reference / TOLERANCES)
    ref_arts = _manifest_artifacts(reference / "manifest.json")
    fresh_arts = _manifest_artifacts(fresh / "manifest.json")
    present = {str(p.relative_to(reference)) for p in reference.rglob("*") if p.is_file()}
    names = sorted(present | required_files(ref_arts, fresh_arts))
    out: list[Mismatch] = []
    with Collect(stats) as col:
        for rel in names:
            r = Path(rel)
            if r.name == TOLERANCES or r.suffix == ".mcap" or r.name == DIGEST or rel == "manifest.json":
                continue
            col.file(rel)
            rpath, fpath = reference / r, fresh / r
            if not rpath.is_file():
                note(1, math.inf, "file")
                out.append(Mismatch(rel, "file", "file", "present" if fpath.is_file() else "missing", "missing",
                                    "present"))
                continue
            if not fpath.is_file():
                note(1, math.inf, "file")
                out.append(Mismatch(rel, "file", "file", "missing", "present", "present"))
                continue
            out += compare_file(fpath, rpath, rel, tol)
        arch_tol = tol.get("archive", {})
        for rel in (n for n in names if Path(n).name == DIGEST):
            arch = str(Path(rel).parent / ARCHIVE)
            col.file(arch)
            out += _compare_archive(fresh / arch, reference / rel, arch, arch_tol)
        col.file("manifest.json")
        out += compare_manifests(fresh / "manifest.json", reference / "manifest.json")
    return out


def _compare_archive(apath: Path, dpath: Path, name: str, arch_tol: dict) -> list[Mismatch]:
    if not dpath.is_file():
        note(1, math.inf, "digest")
        return [Mismatch(name, "reference digest", DIGEST, "", "missing", "present")]
    try:
        ref = json.loads(dpath.read_bytes().decode("utf-8"))
        if not isinstance(ref, dict) or not all(isinstance(v, dict) and isinstance(v.get("signals", {}), dict)
                                                for v in ref.values()):
            raise ValueError("not a digest (topic -> {count, window, signals})")
    except (OSError, ValueError, RecursionError) as err:
        note(1, math.inf, "digest")
        return [Mismatch(name, "reference digest", "readable", "", f"{type(err).__name__}", "readable")]
    if not apath.exists():
        note(1, math.inf, "file")
        return [Mismatch(name, "file", "file", "missing", "present", "present")]
    try:
        fd = digest_archive(apath, arch_tol.get("window", 100))
    except Exception as err:  # a truncated or corrupt archive is a mismatch, not a crash
        note(1, math.inf, "file")
        return [Mismatch(name, "file", "readable", f"{type(err).__name__}: {err}", "readable", "readable")]
    try:
        return compare_digest(fd, ref, name, arch_tol)
    except (KeyError, TypeError, ValueError, AttributeError) as err:   # a digest of the wrong shape
        note(1, math.inf, "digest")
        return [Mismatch(name, "reference digest", "shape", "", f"{type(err).__name__}: {str(err)[:40]}",
                         "a digest")]


def _stage_of(record: dict) -> str:
    return str(record.get("stage"))


def compare_manifests(fresh: Path, reference: Path) -> list[Mismatch]:
    """The same artifacts exist, written by the same stages (hashes may differ). A missing or
    unreadable manifest on either side is a mismatch."""
    note(1)
    if not reference.exists():
        return [Mismatch("manifest.json", "reference file", "file", "", "missing", "present")]
    ra = _manifest_artifacts(reference)
    if ra is None:
        return [Mismatch("manifest.json", "reference file", "readable", "", "unreadable", "readable")]
    if not fresh.exists():
        return [Mismatch("manifest.json", "file", "file", "missing", "present", "present")]
    fa = _manifest_artifacts(fresh)
    if fa is None:
        return [Mismatch("manifest.json", "file", "readable", "unreadable", "readable", "readable")]
    note(len(ra.keys() | fa.keys()))
    out = [Mismatch("manifest.json", rel, "artifact", "missing", _stage_of(ra[rel]), "present")
           for rel in sorted(ra.keys() - fa.keys())]
    out += [Mismatch("manifest.json", rel, "artifact", _stage_of(fa[rel]), "missing", "absent")
            for rel in sorted(fa.keys() - ra.keys())]
    out += [Mismatch("manifest.json", rel, "stage", _stage_of(fa[rel]), _stage_of(ra[rel]), "equal")
            for rel in sorted(fa.keys() & ra.keys()) if _stage_of(fa[rel]) != _stage_of(ra[rel])]
    return out


def _table(rows: list[tuple]) -> list[str]:
    w = [max(len(r[k]) for r in rows) for k in range(len(rows[0]))]
    return ["  ".join(c.ljust(w[k]) for k, c in enumerate(r)).rstrip() for r in rows]


def format_mismatches(rows: list[Mismatch], limit: int | None = None) -> str:
    """The mismatch table (at most ``limit`` rows, the rest counted), and the total."""
    if not rows:
        return "every reference quantity is within tolerance"
    head = ("file", "where", "quantity", "fresh", "reference", "limit")
    shown = rows if limit is None else rows[:limit]
    lines = _table([head] + [(m.file, m.where, m.quantity, m.fresh, m.reference, m.limit) for m in shown])
    if len(shown) < len(rows):
        lines.append(f"... {len(rows) - len(shown)} more (the full list is in the file named below)")
    return "\n".join(lines + [f"{len(rows)} quantities out of tolerance"])


def format_summary(rows: list[Mismatch], stats: dict) -> str:
    """Per file: quantities compared, out of tolerance, the largest relative difference and where."""
    bad: dict[str, int] = {}
    for m in rows:
        bad[m.file] = bad.get(m.file, 0) + 1
    table = [("file", "compared", "out of tolerance", "worst rel. diff", "where")]
    for f in sorted(set(stats) | set(bad), key=lambda f: (-bad.get(f, 0), f)):
        st = stats.get(f, FileStats())
        worst = "-" if st.compared == 0 else ("inf" if math.isinf(st.worst) else f"{st.worst:.3g}")
        table.append((f, str(st.compared), str(bad.get(f, 0)), worst, st.where[:60] if st.worst else ""))
    n_bad = sum(1 for f in table[1:] if f[2] != "0")
    total = sum(s.compared for s in stats.values())
    return "\n".join(_table(table) + [f"{len(table) - 1} files, {total} quantities compared; {n_bad} files and "
                                      f"{len(rows)} quantities out of tolerance"])


def format_report(rows: list[Mismatch], stats: dict, full_list: Path | None = None,
                  limit: int = MAX_ROWS_PRINTED) -> str:
    """What ``make compare`` prints: the summary, then the detail, capped at ``limit`` rows in all
    and ``MAX_ROWS_PER_FILE`` per file (the full list is in ``full_list``)."""
    parts = ["== summary", format_summary(rows, stats)]
    if rows:
        per: dict[str, int] = {}
        shown = []
        for m in rows:
            per[m.file] = per.get(m.file, 0) + 1
            if per[m.file] <= MAX_ROWS_PER_FILE:
                shown.append(m)
        parts += ["", f"== detail (at most {MAX_ROWS_PER_FILE} per file, {limit} in all)"]
        text = format_mismatches(shown, limit)
        lines = text.splitlines()[:-1]
        if len(shown) < len(rows) and not lines[-1].startswith("..."):
            lines.append(f"... {len(rows) - min(len(shown), limit)} more (the full list is in the file named below)")
        parts += lines
    if full_list is not None:
        parts += ["", f"full list ({len(rows)} rows): {full_list}"]
    parts.append("every reference quantity is within tolerance" if not rows
                 else f"{len(rows)} quantities out of tolerance")
    return "\n".join(parts)


#: The mismatch list's columns; its header line is how an earlier list is recognised (``check_mismatch_path``).
MISMATCH_COLUMNS = ("file", "where", "quantity", "fresh", "reference", "limit")
#: Folders of the repository that ``--mismatches`` never writes into (besides the reference set and
#: the cases folder): the package's source, its tests and benchmarks, git's and the venv's folders.
SOURCE_FOLDERS = ("pipeline", "tests", "bench", ".git", ".venv")


def protected_places(reference: Path, cases: Path | None = None) -> list[tuple[Path, str]]:
    """(folder, what it is) that a file the CLI writes besides the run's artifacts may not land in:
    the reference set (the one given and the committed one), the cases folder (the one given and
    ``paper_cases/``) and the repository's source folders."""
    places = [(Path(reference), "the reference set"), (REPO / "artifacts" / "reference", "the committed reference set")]
    if cases is not None:
        places.append((Path(cases), "the cases folder"))
    places.append((REPO / "paper_cases", "the paper's case files (paper_cases/)"))
    places += [(REPO / d, f"the repository's {d}/ folder") for d in SOURCE_FOLDERS]
    out = []
    for folder, what in places:
        try:
            out.append((folder.resolve(), what))
        except (OSError, RuntimeError):
            continue
    return out


def _header(path: Path) -> str | None:
    """The first line of a regular file (read without following a link), None when unreadable."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            return None
        line = fh.read(4096).split(b"\n", 1)[0]
    try:
        return line.decode("utf-8").rstrip("\r")
    except UnicodeDecodeError:
        return None


def check_mismatch_path(path: Path, reference: Path, cases: Path | None = None) -> Path:
    """Where ``compare --mismatches`` may write, checked before anything is regenerated and again
    before writing: a path outside the reference sets, the cases folders and the repository's source
    (``protected_places``), not a link, whose folder is (or can be made) a folder, and that is either
    new or a mismatch list an earlier compare wrote (a CSV whose header is exactly
    ``MISMATCH_COLUMNS``): ``--mismatches artifacts/reference/claims.csv`` replaced the committed
    ledger. InputError (exit 2) naming ``--mismatches`` otherwise. Returns the resolved path."""
    path = Path(path)
    flag = "--mismatches"
    if not str(path).strip():
        raise InputError(path, flag, "empty path: name the CSV file to write")
    if path.is_symlink():
        raise InputError(path, flag, "is a symlink: refused (name the file itself)")
    try:
        real = path.resolve()
    except (OSError, RuntimeError) as err:
        raise InputError(path, flag, f"cannot be resolved ({type(err).__name__})") from None
    if real == real.parent:
        raise InputError(path, flag, "is the filesystem root: name a file")
    for folder, what in protected_places(reference, cases):
        if real == folder or folder in real.parents:
            raise InputError(path, flag, f"lies in {what} ({folder}): refused, the mismatch list would "
                                         f"replace or add to files that compare only reads")
    if real.is_dir():
        raise InputError(path, flag, "is a folder: name the CSV file to write")
    if real.exists():
        if _header(real) != ",".join(MISMATCH_COLUMNS):
            where = " (a file of the repository's top level)" if real.parent == REPO.resolve() else ""
            raise InputError(path, flag, f"exists{where} and is not a mismatch list written by compare (its "
                                         f"first line is not {','.join(MISMATCH_COLUMNS)!r}): refused, "
                                         f"name a new file")
    parent = real.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(path, flag, f"{parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OSError(errno.EACCES, f"cannot write the mismatch list under {parent} (permission denied)", str(path))
    return real


def write_mismatch_list(path: Path, rows: list[Mismatch], reference: Path | None = None,
                        cases: Path | None = None) -> Path:
    """Every mismatch as a CSV (file, where, quantity, fresh, reference, limit), written atomically.

    With ``reference`` (the CLI), the path is checked again (``check_mismatch_path``: the run took
    minutes) and written inside ``confined`` to its folder with the protected places forbidden, the
    confinement every artifact write of a run goes through."""
    frame = pd.DataFrame([(m.file, m.where, m.quantity, m.fresh, m.reference, m.limit) for m in rows],
                         columns=list(MISMATCH_COLUMNS))
    text = frame.to_csv(index=False, lineterminator="\n")
    if reference is None:
        return write_text(path, text)
    real = check_mismatch_path(path, reference, cases)
    with confined(real.parent, forbid=[f for f, _ in protected_places(reference, cases)]):
        write_text(real, text)
    return Path(path)


def reference_files(reference: Path) -> list[str]:
    """The files of a reference set (relative paths): those on disk and those its manifest lists."""
    reference = Path(reference)
    present = [str(p.relative_to(reference)) for p in reference.rglob("*") if p.is_file()
               and p.name != TOLERANCES]
    return sorted(set(present) | set(_manifest_artifacts(reference / "manifest.json") or {}))


def check_reference(reference: Path) -> dict:
    """A reference folder that ``compare`` can use, checked before anything is regenerated: an
    existing folder with a valid tolerance file, every key of the schema and every section naming a
    file of the set (``load_tolerances``; InputError, exit 2, otherwise). Returns the tolerances."""
    reference = Path(reference)
    if not reference.is_dir():
        raise InputError(reference, "--reference", "no such folder (the committed set is artifacts/reference)")
    return load_tolerances(reference / TOLERANCES, files=reference_files(reference))


# --------------------------------------------------------------------------- compare's temporary folder

#: Prefix of the temporary folder ``compare`` regenerates into (in the temp dir).
WORK_PREFIX = "lfc-compare-"
#: The marker in that folder: which process owns it (``work_folder``, ``remove_stale_work_folders``).
OWNER_FILE = ".lfc-owner"
OWNER_TOOL = "pipeline compare"


def _host() -> str:
    return socket.gethostname()


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError, OSError):
        return True                     # exists (another user's), or not ours to judge: alive
    return True


@contextlib.contextmanager
def work_folder():
    """A fresh ``lfc-compare-*`` folder in the temp dir, marked with this process (``OWNER_FILE``:
    pid, host, tool) and removed at the end. A compare killed by a signal cannot remove it: the next
    compare does (``remove_stale_work_folders``)."""
    d = Path(tempfile.mkdtemp(prefix=WORK_PREFIX))
    try:
        fd = os.open(d / OWNER_FILE, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
        with os.fdopen(fd, "wb") as fh:
            fh.write((json.dumps({"pid": os.getpid(), "host": _host(), "tool": OWNER_TOOL}) + "\n").encode("utf-8"))
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


def _owner(d: Path) -> int | None:
    """The pid of a work folder's owner from its marker; None when the marker is missing, not a
    regular file, not ours (another tool, another host: its pids are not this machine's) or unreadable."""
    try:
        fd = os.open(d / OWNER_FILE, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
    except OSError:
        return None
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fh.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_size > 4096 or st.st_uid != os.getuid():
            return None
        try:
            m = json.loads(fh.read().decode("utf-8"))
        except (ValueError, UnicodeDecodeError):
            return None
    if not isinstance(m, dict) or m.get("tool") != OWNER_TOOL or m.get("host") != _host():
        return None
    pid = m.get("pid")
    return pid if isinstance(pid, int) and not isinstance(pid, bool) and pid > 0 else None


def remove_stale_work_folders() -> list[Path]:
    """Remove what a killed ``compare`` left in the temp dir, and nothing else: ``lfc-compare-*``
    folders (real folders, not links, of this user) whose marker (``OWNER_FILE``) names this tool on
    this host and a pid that is not alive, each with the solve-memo folder its run's journal names
    (``artifacts.remove_stale_temps``, under the run's lock: a live holder keeps the folder). A
    folder without a readable marker, or whose owner lives (another compare running now), is kept."""
    tmp = Path(tempfile.gettempdir())
    removed = []
    try:
        entries = sorted(tmp.iterdir())
    except OSError:
        return removed
    from .stages import run_lock

    for d in entries:
        if not d.name.startswith(WORK_PREFIX):
            continue
        try:
            st = os.lstat(d)
        except OSError:
            continue
        if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
            continue
        pid = _owner(d)
        if pid is None or _pid_alive(pid):
            continue
        out = d / "artifacts"
        try:
            if out.is_dir() and not out.is_symlink():
                with run_lock(out, 0.0, lambda s: None):
                    remove_stale_temps(out)
        except (LockBusy, InputError, OSError):
            continue                      # a live process holds its lock, or it is not what we wrote
        shutil.rmtree(d, ignore_errors=True)
        removed.append(d)
    return removed


def _reference_files(artifacts: Path) -> list[Path]:
    """What a run's output folder contributes to the reference set (relative paths): the files its
    manifest lists as written by a stage, and the manifest (not files that merely sit in the
    folder, such as the committed Foxglove layout, which no stage writes)."""
    written = set(_manifest_artifacts(artifacts / "manifest.json") or {}) | {"manifest.json"}
    out = []
    for rel in sorted(written):
        p = artifacts / rel
        if not p.is_file() or rel.split("/")[0] == "reference" or any(s.startswith(".") for s in Path(rel).parts):
            continue
        if ".corrupt-" in p.name or (p.suffix == ".mcap" and p.stat().st_size >= ARCHIVE_COPY_LIMIT):
            continue
        out.append(Path(rel))
    return out


def _overlap(a: Path, b: Path) -> bool:
    a, b = a.resolve(), b.resolve()
    return a == b or a in b.parents or b in a.parents


def verify_source(artifacts: Path) -> dict:
    """The source of ``reference``: a complete run whose manifest parses, has the report's record
    (the last stage, so every stage ran) and whose every listed artifact is on disk with its
    recorded sha256. InputError (exit 2) naming what is wrong otherwise."""
    from ..infra.artifacts import sha256
    from .manifest import manifest_problem

    mpath = artifacts / "manifest.json"
    try:
        m = json.loads(mpath.read_bytes().decode("utf-8"))
    except FileNotFoundError:
        raise InputError(mpath, "<file>", "missing: `reference` copies a complete run (run `make reproduce` "
                                          "first)") from None
    except (ValueError, RecursionError) as err:
        raise InputError(mpath, "<json>", f"does not parse ({type(err).__name__}): not a complete run") from None
    problem = manifest_problem(m)
    if problem is not None:
        raise InputError(mpath, "<manifest>", f"{problem}: not a complete run")
    if "report" not in m["stages"] or not m.get("artifacts"):
        raise InputError(mpath, "stages", "no record of the report stage: the run did not finish")
    for rel, meta in m["artifacts"].items():
        p = artifacts / rel
        if not p.is_file():
            raise InputError(mpath, f"artifacts.{rel}", "listed but missing on disk")
        if p.stat().st_size != meta.get("size", p.stat().st_size) or sha256(p) != meta["sha256"]:
            raise InputError(mpath, f"artifacts.{rel}", "differs from its sha256 in the manifest")
    return m


def source_problem(run_provenance: dict | None, head: dict) -> str | None:
    """Why a run may not become the reference, or None: the reference must be made by the code CI
    runs, so the run's manifest must record a clean tree (``git_dirty`` false) at the commit the
    checkout is at now (``head``: ``provenance()`` of this checkout), and the checkout must be clean."""
    prov = run_provenance or {}
    commit, here = prov.get("git_commit"), head.get("git_commit")
    if prov.get("git_dirty") is not False:
        return ("the run was made from a tree with uncommitted changes" if prov.get("git_dirty")
                else "the run's manifest does not say its tree was clean (no git provenance)")
    if here is None or commit != here:
        return f"the run was made at commit {str(commit)[:12]}, the checkout is at {str(here)[:12]}"
    if head.get("git_dirty") is not False:
        return "the checkout has uncommitted changes to tracked files"
    return None


def stale_stages(reference: Path) -> dict[str, list[str]]:
    """Stages of the reference whose recorded code inputs differ from the checkout's: {stage: files}.

    A stage's key hashes the source of every package module it can reach and the lock file
    (``stages.code_inputs``); the reference manifest records those hashes. A file whose hash differs,
    that is gone, or that the stage would read now and the record lacks, makes the stage stale:
    the reference was not made by this code."""
    from .stages import CASE_STAGES, LOCK, REPORT_MODULE, code_inputs

    m = json.loads((Path(reference) / "manifest.json").read_bytes().decode("utf-8"))
    modules = {s.name: s.module for s in CASE_STAGES}
    out = {}
    for name, rec in sorted(m.get("stages", {}).items()):
        recorded = {k: v for k, v in rec.get("inputs", {}).items()
                    if k.startswith("pipeline/") or k == LOCK.name}
        module = REPORT_MODULE if name == "report" else modules.get(name.split("/")[-1])
        if module is None:
            out[name] = ["<no such stage>"]
            continue
        now = code_inputs(module)
        bad = sorted(k for k in recorded.keys() | now.keys() if recorded.get(k) != now.get(k))
        if bad:
            out[name] = bad
    return out


def write_reference(artifacts: Path, reference: Path, cases=None, allow_dirty: bool = False) -> list[Path]:
    """Refresh the reference set from a run's artifacts (reviewed like code).

    The source must be a complete, verified run (``verify_source``), and the two folders must not
    overlap (the reference may be the source's own ``reference/`` sub-folder, which no stage
    writes). Holding the source's run lock, copies every file of the run (``_reference_files``),
    writes a digest beside every archive, and removes only reference files that an earlier
    ``reference`` wrote (listed in the reference's previous manifest, or a digest beside an archive
    listed there) and this run no longer writes. Nothing else in the folder is touched, and the
    tolerance file stays. ``cases`` is accepted for the old call signature and ignored.

    The run must come from a clean tree at the checkout's commit (``source_problem``), else
    InputError; ``allow_dirty`` copies it anyway, and the copied manifest keeps the record
    (``provenance.git_dirty``, ``git_commit``).
    """
    from .stages import run_lock

    artifacts, reference = Path(artifacts), Path(reference)
    if not artifacts.is_dir():
        raise InputError(artifacts, "--out", "no such folder: `reference` copies a complete run")
    if _overlap(artifacts, reference) and reference.resolve() != (artifacts / "reference").resolve():
        raise InputError(reference, "--reference", f"overlaps the run's folder {artifacts}: refused (the "
                                                   f"reference set may only be its reference/ sub-folder)")
    tol = load_tolerances(reference / TOLERANCES)
    window = tol.get("archive", {}).get("window", 100)
    with run_lock(artifacts, 0.0, lambda s: None):
        source = verify_source(artifacts)
        problem = None if allow_dirty else source_problem(source.get("provenance"), provenance())
        if problem is None and not allow_dirty:
            stale = stale_stages(artifacts)
            if stale:
                problem = (f"{len(stale)} stage record(s) were not made by the checkout's code "
                           f"({', '.join(list(stale)[:3])}{', ...' if len(stale) > 3 else ''})")
        if problem is not None:
            raise InputError(artifacts / "manifest.json", "provenance",
                             f"{problem}: a reference is made by committed code (commit, rerun "
                             f"`make reproduce`, or pass --allow-dirty to record the exception)")
        previous = _manifest_artifacts(reference / "manifest.json") or {}
        ours = {(reference / rel).resolve() for rel in required_files(previous)}
        ours |= {(reference / rel).resolve() for rel in previous}
        written = []
        with confined(reference):
            for rel in _reference_files(artifacts):
                written.append(write_bytes(reference / rel, (artifacts / rel).read_bytes()))
            for arch in sorted(artifacts / rel for rel in (_manifest_artifacts(artifacts / "manifest.json") or {})
                               if Path(rel).name == ARCHIVE and Path(rel).parts[0] != "reference"):
                dig = json.dumps(digest_archive(arch, window), sort_keys=True, separators=(",", ":"),
                                 allow_nan=False)
                written.append(write_text(reference / arch.relative_to(artifacts).parent / DIGEST, dig + "\n"))
        keep = {p.resolve() for p in written} | {(reference / TOLERANCES).resolve()}
        root = reference.resolve()
        emptied = set()
        for p in sorted(ours - keep):
            if p.is_file() and not p.is_symlink() and root in p.parents:
                p.unlink()
                emptied |= {d for d in p.parents if root in d.parents}
        for d in sorted(emptied, key=lambda d: len(d.parts), reverse=True):   # only folders we emptied
            if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
                d.rmdir()
    return written


