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
  within ``atol + rtol * |reference|``;
- ``.json`` (certificates): every leaf by its path; numbers within tolerance,
  text and booleans exactly, keys matching an ``ignore`` glob skipped;
- ``.md``, ``.html``, ``.svg`` (findings, report, DATA.md, SVG figures):
  everything between ``<!-- volatile -->`` and ``<!-- /volatile -->`` (on
  their own lines around a block, or inline around a number) is masked; the text with its numbers cut out must match exactly and each
  number within tolerance (SVG element ids, which hash content, are
  renumbered first);
- ``.png``: same size, and at most ``max_fraction`` of the pixels may differ
  by more than ``channel_threshold`` (0-255) in any channel;
- archives: the digest decoded from the MCAP itself: per topic the sample
  count, per numeric signal and per window of ``window`` samples the min,
  max, mean and ``rough``, the sum of |second difference|. A change of s
  to one sample adds (s, -2s, s) to the second differences, which on a
  smooth response (v'' dt^2 per sample) moves ``rough`` by about 4s, far past the
  tolerance; a window holding a load step (a jump J in d, or a kink) hides a
  change much smaller than J. ``tests/test_compare.py`` measures the share
  of single-sample 10 % changes caught;
- ``manifest.json``: the same artifacts, written by the same stages;
- anything else: the same bytes.
"""
from __future__ import annotations

import fnmatch
import io
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .artifacts import confined, write_bytes, write_text

ARCHIVE = "timeseries.mcap"
DIGEST = "timeseries_digest.json"
TOLERANCES = "tolerances.toml"
ROOT_TOLERANCES = Path(__file__).resolve().parents[1] / "artifacts" / "reference" / TOLERANCES
#: Archives smaller than this are copied into the reference set beside their digest (issue 10: < 2 MB).
ARCHIVE_COPY_LIMIT = 2_000_000
VOLATILE = re.compile(r"<!-- volatile -->.*?<!-- /volatile -->", re.S)
#: A number token: not glued to a word (``case1``, ``C12``, ``fig3_x``, hex ids stay text, compared exactly).
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d{1,3})?(?!\w|\.\w)")
#: matplotlib SVG ids that hash the content they name (clip paths, markers): renumbered before comparing.
SVG_HASH_ID = re.compile(r"\b[pm][0-9a-f]{10}\b")
TEXT_SUFFIXES = {".md", ".html", ".svg", ".txt"}
MAX_ROWS_PER_FILE = 20


@dataclass(frozen=True)
class Mismatch:
    file: str
    where: str
    quantity: str
    fresh: str
    reference: str
    limit: str


def load_tolerances(path: Path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def section(tol: dict, name: str) -> dict:
    """The tolerance section of a file: its stem, else the stem's first ``_`` token, else its suffix
    (``md``, ``html``, ``svg``, ``png``, ...), else ``default``."""
    p = Path(name)
    for k in (p.stem, p.stem.split("_")[0], p.suffix.lstrip(".").lower()):
        if k in tol and isinstance(tol[k], dict):
            return tol[k]
    return tol.get("default", {})


def _within(fv: float, rv: float, atol: float, rtol: float) -> bool:
    if fv == rv or (math.isnan(fv) and math.isnan(rv)):
        return True
    return math.isfinite(fv) and math.isfinite(rv) and abs(fv - rv) <= atol + rtol * abs(rv)


# --------------------------------------------------------------------------- archive digest

def _g8(x) -> float:
    # 8 significant digits: 1e5 times finer than the archive's rtol, and a third of the digest's size
    return float(f"{x:.8g}")


def digest_frame(df: pd.DataFrame, window: int) -> dict:
    """One topic's digest: sample count, and per numeric signal and window the min/max/mean/rough."""
    sig = {}
    n = len(df)
    for col in df.columns:
        if col == "t" or not np.issubdtype(df[col].dtype, np.number):
            continue
        v = df[col].to_numpy(dtype=float)
        # second difference at every sample (zero at the ends): a one-sample change of size s adds
        # (s, -2s, s) to it, far above a smooth response's v'' dt^2 on the sampling grid
        d2 = np.zeros_like(v)
        d2[1:-1] = v[2:] - 2.0 * v[1:-1] + v[:-2]
        starts = range(0, n, window)
        sig[col] = {"min": [_g8(v[s:s + window].min()) for s in starts],
                    "max": [_g8(v[s:s + window].max()) for s in starts],
                    "mean": [_g8(v[s:s + window].mean()) for s in starts],
                    # the window's second differences, with one sample of overlap each side so that an
                    # edge sample's (s, -2s, s) is seen whole by at least one window
                    "rough": [_g8(np.abs(d2[max(s - 1, 0):s + window + 1]).sum()) for s in starts]}
    return {"count": int(n), "window": int(window), "signals": sig}


def digest_archive(path: Path, window: int = 100) -> dict:
    """Per topic :func:`digest_frame` of the decoded archive (a corrupt file raises, never digests)."""
    from .archive import read_topics

    # one pass over the file for every topic (read_topic per topic decompressed every chunk
    # once per topic: 21 passes for the two paper cases)
    return {topic: digest_frame(df, window) for topic, df in read_topics(path).items()}


def compare_digest(fresh: dict, ref: dict, name: str, tol: dict) -> list[Mismatch]:
    out = []
    atol, rtol = tol.get("atol", 0.0), tol.get("rtol", 0.0)
    for topic, rd in ref.items():
        if topic not in fresh:
            out.append(Mismatch(name, topic, "topic", "missing", "present", "present"))
            continue
        fd = fresh[topic]
        if "window" not in rd:
            return [Mismatch(name, topic, "digest format", "windowed", "old (fixed times)",
                             "regenerate with `python -m pipeline reference`")]
        if fd.get("count") != rd.get("count") or fd.get("window") != rd.get("window"):
            out.append(Mismatch(name, topic, "sample count / window", f"{fd.get('count')}/{fd.get('window')}",
                                f"{rd.get('count')}/{rd.get('window')}", "equal"))
            continue
        for sig, rs in rd["signals"].items():
            fs = fd["signals"].get(sig)
            if fs is None:
                out.append(Mismatch(name, topic, sig, "missing", "present", "present"))
                continue
            for stat, rvals in rs.items():
                fvals = fs.get(stat, [])
                for k, rv in enumerate(rvals):
                    fv = fvals[k] if k < len(fvals) else math.nan
                    if not _within(fv, rv, atol, rtol):
                        w = rd["window"]
                        out.append(Mismatch(name, topic, f"{sig} {stat} samples {k * w}-{k * w + w - 1}",
                                            f"{fv:.10g}", f"{rv:.10g}", f"{atol + rtol * abs(rv):.3g}"))
        for sig in fd["signals"].keys() - rd["signals"].keys():
            out.append(Mismatch(name, topic, sig, "present", "missing", "absent"))
    for topic in fresh.keys() - ref.keys():
        out.append(Mismatch(name, topic, "topic", "present", "missing", "absent"))
    return out


# --------------------------------------------------------------------------- tables

def _is_float(s: pd.Series) -> bool:
    return pd.api.types.is_float_dtype(s)


def _text(s: pd.Series) -> np.ndarray:
    """Cells as strings, a missing cell as "" (pandas' str dtype keeps NaN through astype(str))."""
    return np.array(["" if pd.isna(v) else str(v) for v in s], dtype=object)


def compare_table(fresh: pd.DataFrame, ref: pd.DataFrame, name: str, tol: dict) -> list[Mismatch]:
    out = []
    if list(fresh.columns) != list(ref.columns):
        return [Mismatch(name, "header", "columns", ",".join(fresh.columns), ",".join(ref.columns), "equal")]
    if len(fresh) != len(ref):
        return [Mismatch(name, "rows", "row count", str(len(fresh)), str(len(ref)), "equal")]
    ignore = set(tol.get("ignore", []))
    default = tol.get("default", {"atol": 0.0, "rtol": 0.0})
    for col in ref.columns:
        if col in ignore:
            continue
        a, b = fresh[col], ref[col]
        if _is_float(b) or _is_float(a):
            ct = tol.get("columns", {}).get(col, default)
            av, bv = a.to_numpy(dtype=float), b.to_numpy(dtype=float)
            # equal (incl. the same infinity, e.g. an unstable loop's H-inf norm) or both missing
            same = (av == bv) | (np.isnan(av) & np.isnan(bv))
            lim = ct["atol"] + ct["rtol"] * np.abs(bv)
            with np.errstate(invalid="ignore"):
                bad = ~same & ~(np.isfinite(av) & np.isfinite(bv) & (np.abs(av - bv) <= lim))
            for i in np.flatnonzero(bad):
                out.append(Mismatch(name, f"row {i + 2}", col, f"{av[i]:.10g}", f"{bv[i]:.10g}",
                                    f"{lim[i]:.3g}"))
        else:
            bad = _text(a) != _text(b)
            for i in np.flatnonzero(bad):
                out.append(Mismatch(name, f"row {i + 2}", col, str(a.iloc[i]), str(b.iloc[i]), "equal"))
    return out


# --------------------------------------------------------------------------- JSON (certificates)

def _leaves(obj, path=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{path}/{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, obj


def _ignored(path: str, patterns) -> bool:
    parts = re.split(r"[/\[\]]+", path)
    return any(fnmatch.fnmatch(p, pat) for pat in patterns for p in parts if p)


def compare_json(fresh, ref, name: str, tol: dict) -> list[Mismatch]:
    """Every leaf of ``ref`` by its path: numbers within tolerance, the rest exactly."""
    atol, rtol, ignore = tol.get("atol", 0.0), tol.get("rtol", 0.0), tol.get("ignore", [])
    fl = {p: v for p, v in _leaves(fresh) if not _ignored(p, ignore)}
    rl = {p: v for p, v in _leaves(ref) if not _ignored(p, ignore)}
    out = [Mismatch(name, p, "key", "missing", "present", "present") for p in sorted(rl.keys() - fl.keys())]
    out += [Mismatch(name, p, "key", "present", "missing", "absent") for p in sorted(fl.keys() - rl.keys())]
    for p in sorted(rl.keys() & fl.keys()):
        fv, rv = fl[p], rl[p]
        num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)  # noqa: E731
        if num(fv) and num(rv):
            if not _within(float(fv), float(rv), atol, rtol):
                out.append(Mismatch(name, p, "value", f"{fv:.10g}", f"{rv:.10g}", f"{atol + rtol * abs(rv):.3g}"))
        elif fv != rv or type(fv) is not type(rv):
            out.append(Mismatch(name, p, "value", str(fv)[:60], str(rv)[:60], "equal"))
    return out


# --------------------------------------------------------------------------- text (markdown, html, svg)

def mask_volatile(text: str) -> str:
    return VOLATILE.sub("<!-- volatile -->", text)


def _renumber_ids(text: str) -> str:
    ids: dict[str, str] = {}
    return SVG_HASH_ID.sub(lambda m: ids.setdefault(m.group(0), f"id{len(ids)}"), text)


def printed_unit(token: str) -> float:
    """One unit in the last printed digit of a decimal number token; 0 for an integer (ids, counts, indices).

    A number rendered to a few digits may round the other way after a change
    well inside the table tolerance, so text numbers get this much extra room.
    """
    mant, _, exp = token.lower().partition("e")
    if "." not in mant and not exp:
        return 0.0
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (int(exp or 0) - decimals)


def split_numbers(text: str) -> tuple[list[str], list[tuple[int, float, float]]]:
    """``text`` (volatile blocks masked, hashed ids renumbered) as lines with numbers cut out, and the
    numbers as (line, value, printed unit)."""
    text = _renumber_ids(mask_volatile(text))
    skeleton, numbers = [], []
    for k, line in enumerate(text.splitlines()):
        def cut(m, k=k):
            v = float(m.group(0))
            if not math.isfinite(v) or (v != 0 and not 1e-300 < abs(v) < 1e300):
                return m.group(0)                   # e.g. a commit hash like 771e656: text
            numbers.append((k + 1, v, printed_unit(m.group(0))))
            return "#"
        skeleton.append(NUMBER.sub(cut, line))
    return skeleton, numbers


def compare_text(fresh: str, ref: str, name: str, tol: dict) -> list[Mismatch]:
    if fresh == ref:
        # the same text has the same skeleton and the same numbers (NUMBER matches finite
        # decimals only): nothing to report, without splitting ~1 MB of SVG twice
        return []
    atol, rtol = tol.get("atol", 0.0), tol.get("rtol", 0.0)
    fs, fn = split_numbers(fresh)
    rs, rn = split_numbers(ref)
    if fs != rs:
        k = next((i for i, (a, b) in enumerate(zip(fs, rs)) if a != b), min(len(fs), len(rs)))
        fl = fs[k] if k < len(fs) else "<end of file>"
        rl = rs[k] if k < len(rs) else "<end of file>"
        return [Mismatch(name, f"line {k + 1}", "text", fl[:70], rl[:70], "equal")]
    out = []
    for (line, fv, _), (_, rv, unit) in zip(fn, rn):
        if not _within(fv, rv, atol + unit, rtol):
            out.append(Mismatch(name, f"line {line}", "number", f"{fv:.10g}", f"{rv:.10g}",
                                f"{atol + unit + rtol * abs(rv):.3g}"))
    return out


# --------------------------------------------------------------------------- images

def compare_png(fresh: Path, ref: Path, name: str, tol: dict) -> list[Mismatch]:
    from PIL import Image

    try:
        data = fresh.read_bytes()
        if data == ref.read_bytes():
            # the same bytes are the same pixels: only readability is left to check (verify()
            # walks the chunks and their CRCs without decoding the image)
            Image.open(io.BytesIO(data)).verify()
            return []
        a = np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"), dtype=np.int16)
    except Exception as err:                     # an unreadable PNG is a mismatch, not a crash
        return [Mismatch(name, "file", "readable", f"{type(err).__name__}", "readable", "readable")]
    b = np.asarray(Image.open(ref).convert("RGBA"), dtype=np.int16)
    if a.shape != b.shape:
        return [Mismatch(name, "image", "size", "x".join(map(str, a.shape[:2])), "x".join(map(str, b.shape[:2])),
                         "equal")]
    thr, frac = tol.get("channel_threshold", 0), tol.get("max_fraction", 0.0)
    differ = float((np.abs(a - b).max(axis=2) > thr).mean())
    if differ > frac:
        return [Mismatch(name, "image", f"pixels off by > {thr}", f"{differ:.3%}", "0", f"{frac:.3%}")]
    return []


# --------------------------------------------------------------------------- folders

def _skip_in_reference(rel: Path) -> bool:
    return rel.name in (TOLERANCES, "manifest.json") or rel.name == DIGEST or rel.suffix == ".mcap"


def compare_file(fpath: Path, rpath: Path, rel: str, tol: dict) -> list[Mismatch]:
    sec = section(tol, rpath.name)
    suffix = rpath.suffix.lower()
    try:
        if suffix == ".csv":
            return compare_table(pd.read_csv(fpath), pd.read_csv(rpath), rel, sec)
        if suffix == ".json":
            return compare_json(json.loads(fpath.read_text()), json.loads(rpath.read_text()), rel, sec)
        if suffix in TEXT_SUFFIXES:
            return compare_text(fpath.read_text(), rpath.read_text(), rel, sec)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as err:
        return [Mismatch(rel, "file", "readable", f"{type(err).__name__}", "readable", "readable")]
    if suffix == ".png":
        return compare_png(fpath, rpath, rel, sec)
    same = fpath.read_bytes() == rpath.read_bytes()
    return [] if same else [Mismatch(rel, "file", "bytes", "differ", "reference", "equal")]


def compare_dirs(fresh: Path, reference: Path) -> list[Mismatch]:
    """Every reference file (tables, certificates, text, figures, archive digests) against the fresh artifacts."""
    tol = load_tolerances(reference / TOLERANCES)
    out = []
    for rpath in sorted(p for p in reference.rglob("*") if p.is_file()):
        rel = rpath.relative_to(reference)
        if _skip_in_reference(rel):
            continue
        fpath = fresh / rel
        if not fpath.is_file():
            out.append(Mismatch(str(rel), "file", "file", "missing", "present", "present"))
            continue
        rows = compare_file(fpath, rpath, str(rel), tol)
        if len(rows) > MAX_ROWS_PER_FILE:
            rows = rows[:MAX_ROWS_PER_FILE] + [Mismatch(str(rel), "...", f"{len(rows) - MAX_ROWS_PER_FILE} more",
                                                        "", "", "")]
        out += rows
    arch_tol = tol.get("archive", {})
    for rpath in sorted(reference.rglob(DIGEST)):
        rel = rpath.relative_to(reference)
        apath = fresh / rel.parent / ARCHIVE
        if not apath.exists():
            out.append(Mismatch(str(rel.parent / ARCHIVE), "file", "file", "missing", "present", "present"))
            continue
        try:
            fd = digest_archive(apath, arch_tol.get("window", 100))
        except Exception as err:  # a truncated or corrupt archive is a mismatch, not a crash
            out.append(Mismatch(str(rel.parent / ARCHIVE), "file", "readable", f"{type(err).__name__}: {err}",
                                "readable", "readable"))
            continue
        rows = compare_digest(fd, json.loads(rpath.read_text()), str(rel.parent / ARCHIVE), arch_tol)
        out += rows[:MAX_ROWS_PER_FILE] + ([Mismatch(str(rel.parent / ARCHIVE), "...",
                                                     f"{len(rows) - MAX_ROWS_PER_FILE} more", "", "", "")]
                                           if len(rows) > MAX_ROWS_PER_FILE else [])
    out += compare_manifests(fresh / "manifest.json", reference / "manifest.json")
    return out


def compare_manifests(fresh: Path, reference: Path) -> list[Mismatch]:
    """The same artifacts exist, written by the same stages (hashes may differ)."""
    if not reference.exists():
        return []
    if not fresh.exists():
        return [Mismatch("manifest.json", "file", "file", "missing", "present", "present")]
    fa = json.loads(fresh.read_text()).get("artifacts", {})
    ra = json.loads(reference.read_text()).get("artifacts", {})
    out = [Mismatch("manifest.json", rel, "artifact", "missing", ra[rel]["stage"], "present")
           for rel in sorted(ra.keys() - fa.keys())]
    out += [Mismatch("manifest.json", rel, "artifact", fa[rel]["stage"], "missing", "absent")
            for rel in sorted(fa.keys() - ra.keys())]
    out += [Mismatch("manifest.json", rel, "stage", fa[rel]["stage"], ra[rel]["stage"], "equal")
            for rel in sorted(fa.keys() & ra.keys()) if fa[rel]["stage"] != ra[rel]["stage"]]
    return out


def format_mismatches(rows: list[Mismatch]) -> str:
    if not rows:
        return "every reference quantity is within tolerance"
    head = ("file", "where", "quantity", "fresh", "reference", "limit")
    table = [head] + [(m.file, m.where, m.quantity, m.fresh, m.reference, m.limit) for m in rows]
    w = [max(len(r[k]) for r in table) for k in range(len(head))]
    lines = ["  ".join(c.ljust(w[k]) for k, c in enumerate(r)) for r in table]
    total = sum(int(m.quantity.split()[0]) if m.where == "..." else 1 for m in rows)
    return "\n".join(lines + [f"{total} quantities out of tolerance"])


def _reference_files(artifacts: Path) -> list[Path]:
    """What a run's output folder contributes to the reference set (relative paths): the files its
    manifest lists as written by a stage, and the manifest (not files that merely sit in the
    folder, such as the committed Foxglove layout, which no stage writes)."""
    out = []
    written = None
    mpath = artifacts / "manifest.json"
    if mpath.exists():
        try:
            written = set(json.loads(mpath.read_text()).get("artifacts", {})) | {"manifest.json"}
        except (ValueError, AttributeError):
            written = None
    for p in sorted(artifacts.rglob("*")):
        rel = p.relative_to(artifacts)
        if not p.is_file() or rel.parts[0] == "reference" or any(s.startswith(".") for s in rel.parts):
            continue
        if written is not None and str(rel) not in written:
            continue
        if ".corrupt-" in p.name or (p.suffix == ".mcap" and p.stat().st_size >= ARCHIVE_COPY_LIMIT):
            continue
        out.append(rel)
    return out


def write_reference(artifacts: Path, reference: Path, cases=None) -> list[Path]:
    """Refresh the reference set from a run's artifacts (reviewed like code).

    Copies every file of the run (``_reference_files``), writes a digest
    beside every archive, and removes reference files the run no longer
    writes (the tolerance file stays). ``cases`` is accepted for the old
    call signature and ignored: the set is whatever the run wrote.
    """
    artifacts, reference = Path(artifacts), Path(reference)
    tol = load_tolerances(reference / TOLERANCES)
    window = tol.get("archive", {}).get("window", 100)
    written = []
    with confined(reference):
        for rel in _reference_files(artifacts):
            written.append(write_bytes(reference / rel, (artifacts / rel).read_bytes()))
        for arch in sorted(p for p in artifacts.rglob(ARCHIVE) if "reference" not in p.relative_to(artifacts).parts):
            dig = json.dumps(digest_archive(arch, window), sort_keys=True, separators=(",", ":"), allow_nan=False)
            written.append(write_text(reference / arch.relative_to(artifacts).parent / DIGEST, dig + "\n"))
    keep = {p.resolve() for p in written} | {(reference / TOLERANCES).resolve()}
    for p in sorted(reference.rglob("*")):
        if p.is_file() and p.resolve() not in keep:
            p.unlink()
    for d in sorted((p for p in reference.rglob("*") if p.is_dir()), reverse=True):
        if not any(d.iterdir()):
            d.rmdir()
    return written


def png_bytes_of(array: np.ndarray) -> bytes:
    """PNG bytes of an RGBA uint8 array (tests build deliberate figure changes with it)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()
