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

from ..infra.artifacts import confined, write_bytes, write_text
from ..infra.errors import InputError
from ..infra.paths import REPO

ARCHIVE = "timeseries.mcap"
DIGEST = "timeseries_digest.json"
TOLERANCES = "tolerances.toml"
ROOT_TOLERANCES = REPO / "artifacts" / "reference" / TOLERANCES
#: Archives smaller than this are copied into the reference set beside their digest (issue 10: < 2 MB).
ARCHIVE_COPY_LIMIT = 2_000_000
VOLATILE = re.compile(r"<!-- volatile -->.*?<!-- /volatile -->", re.S)
#: A number token: not glued to a word (``case1``, ``C12``, ``fig3_x``, hex ids stay text, compared exactly).
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d{1,3})?(?!\w|\.\w)")
#: matplotlib SVG ids that hash the content they name (clip paths, markers): renumbered before comparing.
SVG_HASH_ID = re.compile(r"\b[pm][0-9a-f]{10}\b")
TEXT_SUFFIXES = {".md", ".html", ".svg", ".txt"}
MAX_ROWS_PER_FILE = 20
#: Detail rows printed by ``make compare`` after the summary (the full list goes to a file).
MAX_ROWS_PRINTED = 200
#: Mean |channel difference| (0-255) of a PNG beyond which it changed as a whole (``[png]`` may set
#: ``max_mean_difference``): solver round-off moves a few edge pixels, ~0.01 on average.
MAX_MEAN_DIFFERENCE = 1.0


@dataclass(frozen=True)
class Mismatch:
    file: str
    where: str
    quantity: str
    fresh: str
    reference: str
    limit: str


#: Keys of a tolerance section that hold numbers, with their least allowed value.
_NUMERIC_KEYS = {"atol": 0.0, "rtol": 0.0, "channel_threshold": 0.0, "max_fraction": 0.0,
                 "max_mean_difference": 0.0, "window": 1, "max_rows_off": 0}


def load_tolerances(path: Path) -> dict:
    """The tolerance file, validated: a file that does not parse, or a tolerance that is not a finite
    number >= its least value (``window`` an integer >= 1), is an InputError naming the key (exit 2)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            tol = tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(path, "<file>", "no such file: a reference set needs its tolerances.toml") from None
    except IsADirectoryError:
        raise InputError(path, "<file>", "is a folder, not the tolerance file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(path, "<toml>", f"not valid TOML ({err})") from None
    _check_tolerances(path, tol, "")
    return tol


def _check_tolerances(path: Path, table: dict, where: str) -> None:
    for key, v in table.items():
        fld = f"{where}.{key}" if where else key
        if key == "ignore":
            if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
                raise InputError(path, fld, "must be an array of strings (column names or globs)")
        elif key == "equivalent":
            if not isinstance(v, list) or not all(isinstance(c, list) and len(c) >= 2 and
                                                  all(isinstance(w, str) and w for w in c) for c in v):
                raise InputError(path, fld, "must be an array of arrays of words (each a class of words "
                                            "that compare as equal)")
        elif key == "via":
            if v != "png":
                raise InputError(path, fld, f'must be "png" (an SVG compared through its PNG twin), got {str(v)[:40]!r}')
        elif key == "by":
            if not isinstance(v, str) or not v:
                raise InputError(path, fld, "must be a column name (the column whose value picks `rows`)")
        elif isinstance(v, dict):
            _check_tolerances(path, v, fld)
        elif key in _NUMERIC_KEYS:
            least = _NUMERIC_KEYS[key]
            ok = (not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v >= least
                  and (key != "window" or isinstance(v, int)))
            if not ok:
                kind = "an integer >= 1" if key == "window" else f"a finite number >= {least:g}"
                raise InputError(path, fld, f"must be {kind}, got {str(v)[:40]!r}")


def section(tol: dict, name: str) -> dict:
    """The tolerance section of a file: its name (``["fronts.csv"]``), else its stem, else the stem's
    first ``_`` token, else its suffix (``md``, ``html``, ``svg``, ``png``, ...), else ``default``."""
    p = Path(name)
    for k in (p.name, p.stem, p.stem.split("_")[0], p.suffix.lstrip(".").lower()):
        if k in tol and isinstance(tol[k], dict):
            return tol[k]
    return tol.get("default", {})


def _within(fv: float, rv: float, atol: float, rtol: float, where: str = "") -> bool:
    note(1, rel_diff(fv, rv), where)
    if fv == rv or (math.isnan(fv) and math.isnan(rv)):
        return True
    return math.isfinite(fv) and math.isfinite(rv) and abs(fv - rv) <= atol + rtol * abs(rv)


def rel_diff(fv: float, rv: float) -> float:
    """|fresh - reference| / max(|fresh|, |reference|): 0 for equal values, at most 2, inf when one
    side is missing or not finite (symmetric, so an exact zero on one side gives 1, not inf)."""
    if fv == rv or (math.isnan(fv) and math.isnan(rv)):
        return 0.0
    if not (math.isfinite(fv) and math.isfinite(rv)):
        return math.inf
    return abs(fv - rv) / max(abs(fv), abs(rv))


# --------------------------------------------------------------------------- per-file statistics

@dataclass
class FileStats:
    """What one file's comparison covered: quantities compared, and the largest relative difference."""

    compared: int = 0
    worst: float = 0.0
    where: str = ""


#: The statistics of the comparison running now (``collect_stats``), per file; None when not collecting.
_STATS: dict | None = None
_CURRENT: list[str] = [""]


def note(n: int, rel: float = 0.0, where: str = "") -> None:
    """Count ``n`` quantities of the current file, and a relative difference at ``where``."""
    if _STATS is None:
        return
    st = _STATS.setdefault(_CURRENT[0], FileStats())
    st.compared += n
    if rel > st.worst:
        st.worst, st.where = rel, where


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
    from ..simulation.archive import read_topics

    # one pass over the file for every topic (read_topic per topic decompressed every chunk
    # once per topic: 21 passes for the two paper cases)
    return {topic: digest_frame(df, window) for topic, df in read_topics(path).items()}


def compare_digest(fresh: dict, ref: dict, name: str, tol: dict) -> list[Mismatch]:
    out = []
    for topic, rd in ref.items():
        if topic not in fresh:
            out.append(Mismatch(name, topic, "topic", "missing", "present", "present"))
            continue
        fd = fresh[topic]
        if "window" not in rd:
            return [Mismatch(name, topic, "digest format", "windowed", "old (fixed times)",
                             "regenerate with `python -m pipeline reference`")]
        if fd.get("count") != rd.get("count") or fd.get("window") != rd.get("window"):
            note(1, math.inf, f"{topic} sample count")
            out.append(Mismatch(name, topic, "sample count / window", f"{fd.get('count')}/{fd.get('window')}",
                                f"{rd.get('count')}/{rd.get('window')}", "equal"))
            continue
        for sig, rs in rd["signals"].items():
            fs = fd["signals"].get(sig)
            if fs is None:
                out.append(Mismatch(name, topic, sig, "missing", "present", "present"))
                continue
            st = tol.get("signals", {}).get(sig, {})
            atol, rtol = st.get("atol", tol.get("atol", 0.0)), st.get("rtol", tol.get("rtol", 0.0))
            for stat, rvals in rs.items():
                fvals = fs.get(stat, [])
                for k, rv in enumerate(rvals):
                    fv = fvals[k] if k < len(fvals) else math.nan
                    w = rd["window"]
                    if not _within(fv, rv, atol, rtol, f"{topic} {sig} {stat} samples {k * w}-{k * w + w - 1}"):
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
        note(1, math.inf, "header")
        return [Mismatch(name, "header", "columns", ",".join(fresh.columns), ",".join(ref.columns), "equal")]
    if len(fresh) != len(ref):
        note(1, math.inf, "row count")
        return [Mismatch(name, "rows", "row count", str(len(fresh)), str(len(ref)), "equal")]
    ignore = set(tol.get("ignore", []))
    default = tol.get("default", {"atol": 0.0, "rtol": 0.0})
    by, rows = tol.get("by"), tol.get("rows", {})
    group = _text(ref[by]) if by in ref.columns and rows else None
    for col in ref.columns:
        if col in ignore:
            continue
        a, b = fresh[col], ref[col]
        ct = tol.get("columns", {}).get(col, default)
        if _is_float(b) or _is_float(a):
            av, bv = a.to_numpy(dtype=float), b.to_numpy(dtype=float)
            # equal (incl. the same infinity, e.g. an unstable loop's H-inf norm) or both missing
            same = (av == bv) | (np.isnan(av) & np.isnan(bv))
            atol = np.full(len(bv), float(ct["atol"]))
            rtol = np.full(len(bv), float(ct["rtol"]))
            if group is not None and col not in tol.get("columns", {}):
                # a tidy table's rows hold different quantities (``by`` names the column that says
                # which): each its own tolerance, ``rows`` keyed by that column's value
                for g, gt in rows.items():
                    m = group == g
                    atol[m], rtol[m] = gt["atol"], gt["rtol"]
            lim = atol + rtol * np.abs(bv)
            with np.errstate(invalid="ignore", divide="ignore"):
                bad = ~same & ~(np.isfinite(av) & np.isfinite(bv) & (np.abs(av - bv) <= lim))
                rel = np.where(same, 0.0, np.where(np.isfinite(av) & np.isfinite(bv),
                                                   np.abs(av - bv) / np.maximum(np.abs(av), np.abs(bv)), np.inf))
            if len(rel):
                k = int(np.argmax(rel))
                note(len(rel), float(rel[k]), f"row {k + 2} {col}")
            for i in np.flatnonzero(bad):
                out.append(Mismatch(name, f"row {i + 2}", col, f"{av[i]:.10g}", f"{bv[i]:.10g}",
                                    f"{lim[i]:.3g}"))
        else:
            fa, ra = _text(a), _text(b)
            bad = fa != ra
            for i in np.flatnonzero(bad):
                # words exactly, the numbers in them (a reason quotes a margin) within the column's tolerance
                bad[i] = not text_within(fa[i], ra[i], ct["atol"], ct["rtol"], tol.get("equivalent"))
            note(len(bad), float(bad.any()), f"row {int(np.argmax(bad)) + 2} {col}" if bad.any() else "")
            for i in np.flatnonzero(bad):
                out.append(Mismatch(name, f"row {i + 2}", col, str(a.iloc[i]), str(b.iloc[i]), "equal"))
    off = tol.get("max_rows_off", 0)
    if out and off and len({m.where for m in out}) <= off:
        # a sampled study's rows near a threshold (a Monte Carlo draw at the stability boundary, a
        # response that settles within a sample of the horizon) change class with the floating-point
        # path; the study is compared at the level it reports (its summary table), and at most
        # ``max_rows_off`` of its rows may differ here
        return []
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


def _top_key(path: str) -> str:
    """The first key of a leaf's path: ``/point/P[0][1]`` -> ``point``."""
    return path.strip("/").split("/")[0].split("[")[0]


def _is_number(v) -> bool:
    """A JSON leaf compared by value: an int or a float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _float(v) -> float:
    try:
        return float(v)
    except OverflowError:                   # a JSON integer beyond the float range
        return math.inf if v > 0 else -math.inf


def compare_json(fresh, ref, name: str, tol: dict) -> list[Mismatch]:
    """Every leaf of ``ref`` by its path: numbers within tolerance, the rest exactly."""
    atol, rtol, ignore = tol.get("atol", 0.0), tol.get("rtol", 0.0), tol.get("ignore", [])
    fl = {p: v for p, v in _leaves(fresh) if not _ignored(p, ignore)}
    rl = {p: v for p, v in _leaves(ref) if not _ignored(p, ignore)}
    out = [Mismatch(name, p, "key", "missing", "present", "present") for p in sorted(rl.keys() - fl.keys())]
    out += [Mismatch(name, p, "key", "present", "missing", "absent") for p in sorted(fl.keys() - rl.keys())]
    keys = tol.get("keys", {})
    for p in sorted(rl.keys() & fl.keys()):
        fv, rv = fl[p], rl[p]
        kt = keys.get(_top_key(p), {})           # the top-level key's own tolerance, if it has one
        ka, kr = kt.get("atol", atol), kt.get("rtol", rtol)
        if _is_number(fv) and _is_number(rv):
            if not _within(_float(fv), _float(rv), ka, kr, p):
                out.append(Mismatch(name, p, "value", f"{fv:.10g}", f"{rv:.10g}", f"{ka + kr * abs(rv):.3g}"))
        else:
            differ = fv != rv or type(fv) is not type(rv)
            if differ and isinstance(fv, str) and isinstance(rv, str):
                differ = not text_within(fv, rv, ka, kr, tol.get("equivalent"))
            note(1, float(differ), p)
            if differ:
                out.append(Mismatch(name, p, "value", str(fv)[:60], str(rv)[:60], "equal"))
    return out


# --------------------------------------------------------------------------- text (markdown, html, svg)

#: A table the report renders verbatim from a CSV that ``compare`` checks on its own, with that file's
#: tolerances (report.py ``copy_of``): masked here, its name kept. Measured why: Appendix C renders
#: formulations.csv, whose boundary-optimum rows move by up to 12x across floating-point paths, and
#: one tolerance for every number of report.md had to be rtol 40 to cover them.
COPY = re.compile(r"(<!-- copy of [^>]*-->).*?<!-- /copy -->", re.S)


def mask_volatile(text: str) -> str:
    return COPY.sub(r"\1", VOLATILE.sub("<!-- volatile -->", text))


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


#: An image embedded in the self-contained HTML report: the same bytes as the figure's PNG, which is
#: compared as an image (a base64 payload compared as text fails on any pixel).
_DATA_URI = re.compile(r"data:image/[a-z+.-]+;base64,[A-Za-z0-9+/=]+")


def split_numbers(text: str) -> tuple[list[str], list[tuple[int, float, float]]]:
    """``text`` (volatile blocks masked, hashed ids renumbered) as lines with numbers cut out, and the
    numbers as (line, value, printed unit)."""
    text = _DATA_URI.sub("data:image;base64,(the figure's own file is compared)", _renumber_ids(mask_volatile(text)))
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


def canon(text: str, equivalent) -> str:
    """``text`` with every word of a class of ``equivalent`` (tolerances.toml, top level) replaced by the
    class's first word: words that say the same thing for the comparison (a solver's status words are
    advice; the numpy re-check decides)."""
    for words in equivalent or ():
        for w in words[1:]:
            text = re.sub(rf"\b{re.escape(w)}\b", words[0], text)
    return text


def text_within(fresh: str, ref: str, atol: float, rtol: float, equivalent=()) -> bool:
    """A text cell (a reason, a note, a status with a margin) against the reference's: the words
    exactly (up to ``equivalent``), every number within atol + rtol |ref| plus one unit of its last
    printed digit."""
    if fresh == ref:
        return True
    fresh, ref = canon(fresh, equivalent), canon(ref, equivalent)
    fs, fn = split_numbers(fresh)
    rs, rn = split_numbers(ref)
    return fs == rs and all(abs(fv - rv) <= atol + unit + rtol * abs(rv) for (_, fv, _), (_, rv, unit) in zip(fn, rn))


def compare_text(fresh: str, ref: str, name: str, tol: dict) -> list[Mismatch]:
    if fresh == ref:
        note(fresh.count("\n") + 1)
        # the same text has the same skeleton and the same numbers (NUMBER matches finite
        # decimals only): nothing to report, without splitting ~1 MB of SVG twice
        return []
    atol, rtol = tol.get("atol", 0.0), tol.get("rtol", 0.0)
    fs, fn = split_numbers(canon(fresh, tol.get("equivalent")))
    rs, rn = split_numbers(canon(ref, tol.get("equivalent")))
    if fs != rs:
        k = next((i for i, (a, b) in enumerate(zip(fs, rs)) if a != b), min(len(fs), len(rs)))
        fl = fs[k] if k < len(fs) else "<end of file>"
        rl = rs[k] if k < len(rs) else "<end of file>"
        note(1, math.inf, f"line {k + 1}")
        return [Mismatch(name, f"line {k + 1}", "text", fl[:70], rl[:70], "equal")]
    out = []
    note(len(fs))                             # the text lines, compared exactly
    for (line, fv, _), (_, rv, unit) in zip(fn, rn):
        if not _within(fv, rv, atol + unit, rtol, f"line {line}"):
            out.append(Mismatch(name, f"line {line}", "number", f"{fv:.10g}", f"{rv:.10g}",
                                f"{atol + unit + rtol * abs(rv):.3g}"))
    return out


# --------------------------------------------------------------------------- images

def _decode_png(data: bytes) -> np.ndarray:
    from PIL import Image

    img = Image.open(io.BytesIO(data))
    img.load()
    return np.asarray(img.convert("RGBA"), dtype=np.int16)


def _unexplained(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per pixel of ``a``, its smallest difference (largest channel) from a pixel of ``b`` in its
    3 x 3 neighbourhood: a curve moved by a sub-pixel round-off shifts its anti-aliased edge by at
    most one pixel, so it is explained (small); a line drawn or removed, a curve moved further, or a
    colour changed everywhere is not."""
    h, w = a.shape[:2]
    pad = np.pad(b, ((1, 1), (1, 1), (0, 0)), mode="edge")
    best = None
    for dy in range(3):
        for dx in range(3):
            d = np.abs(a - pad[dy:dy + h, dx:dx + w]).max(axis=2)
            best = d if best is None else np.minimum(best, d)
    return best


def compare_png(fresh: Path, ref: Path, name: str, tol: dict) -> list[Mismatch]:
    """Same size; pixels off by more than ``channel_threshold`` after a one-pixel shift
    (``_unexplained``, both ways) at most ``max_fraction`` of the image; the mean of that difference
    at most ``max_mean_difference`` (a figure darkened or recoloured everywhere by less than the
    threshold). An unreadable PNG on either side is a mismatch."""
    from PIL import Image

    note(1)
    try:
        rdata = ref.read_bytes()
        b = _decode_png(rdata)
    except Exception as err:                     # a corrupt reference is a mismatch too, not an exit 4
        return [Mismatch(name, "reference file", "readable", "", f"{type(err).__name__}", "readable")]
    try:
        data = fresh.read_bytes()
        if data == rdata:
            # the same bytes are the same pixels: only readability is left to check (done above:
            # the reference decoded)
            Image.open(io.BytesIO(data)).verify()
            return []
        a = _decode_png(data)
    except Exception as err:                     # an unreadable PNG is a mismatch, not a crash
        return [Mismatch(name, "file", "readable", f"{type(err).__name__}", "readable", "readable")]
    if a.shape != b.shape:
        return [Mismatch(name, "image", "size", "x".join(map(str, a.shape[:2])), "x".join(map(str, b.shape[:2])),
                         "equal")]
    thr, frac = tol.get("channel_threshold", 0), tol.get("max_fraction", 0.0)
    mean_lim = tol.get("max_mean_difference", MAX_MEAN_DIFFERENCE)
    out = []
    diff = np.maximum(_unexplained(a, b), _unexplained(b, a))
    bad = diff > thr
    differ = float(bad.mean())
    mean = float(diff.mean())
    if _STATS is not None:
        st = _STATS.setdefault(_CURRENT[0], FileStats())
        if differ > st.worst:
            st.worst, st.where = differ, "share of pixels changed"
    if differ > frac:
        ys, xs = np.nonzero(bad)
        out.append(Mismatch(name, f"image, pixels x {xs.min()}-{xs.max()}, y {ys.min()}-{ys.max()}",
                            f"pixels off by > {thr}", f"{differ:.3%}", "0", f"{frac:.3%}"))
    if mean > mean_lim:
        out.append(Mismatch(name, "image", "mean channel difference (after a 1-pixel shift)", f"{mean:.3g}", "0",
                            f"{mean_lim:g}"))
    return out


# --------------------------------------------------------------------------- folders

def compare_svg_via_png(fresh: Path, name: str) -> list[Mismatch]:
    """An SVG whose figure is also written as PNG (the same figure, code and data): its geometry is
    compared through that PNG (a file of the reference on its own), and the SVG itself must be a
    readable SVG document. Why not as text: matplotlib simplifies paths, so the number of vertices
    of a curve changes when the data move by 1e-4 (measured: fig7's SVG, 15532 vs 15572 numbers
    across two BLAS core types), and text drawn as glyph paths turns a count of 71 into another
    glyph for 72."""
    import xml.etree.ElementTree as ET

    note(1)
    try:
        root = ET.fromstring(fresh.read_bytes())
    except (ET.ParseError, OSError) as err:
        return [Mismatch(name, "file", "readable SVG", type(err).__name__, "readable", "readable")]
    if not root.tag.endswith("svg"):
        return [Mismatch(name, "file", "root element", root.tag[:40], "svg", "svg")]
    return []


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


class _Collect:
    """The per-file statistics of one ``compare_dirs`` (``note``)."""

    def __init__(self, stats: dict | None):
        self.stats = stats

    def __enter__(self):
        global _STATS
        self.saved = _STATS
        _STATS = self.stats
        return self

    def file(self, rel: str):
        _CURRENT[0] = rel
        if self.stats is not None:
            self.stats.setdefault(rel, FileStats())

    def __exit__(self, *exc):
        global _STATS
        _STATS = self.saved
        _CURRENT[0] = ""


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
    with _Collect(stats) as col:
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


def write_mismatch_list(path: Path, rows: list[Mismatch]) -> Path:
    """Every mismatch as a CSV (file, where, quantity, fresh, reference, limit), written atomically."""
    frame = pd.DataFrame([(m.file, m.where, m.quantity, m.fresh, m.reference, m.limit) for m in rows],
                         columns=["file", "where", "quantity", "fresh", "reference", "limit"])
    return write_text(path, frame.to_csv(index=False, lineterminator="\n"))


def check_reference(reference: Path) -> dict:
    """A reference folder that ``compare`` can use, checked before anything is regenerated: an
    existing folder with a valid tolerance file (InputError, exit 2, otherwise). Returns the
    tolerances."""
    reference = Path(reference)
    if not reference.is_dir():
        raise InputError(reference, "--reference", "no such folder (the committed set is artifacts/reference)")
    return load_tolerances(reference / TOLERANCES)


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
    from .stages import manifest_problem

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


def write_reference(artifacts: Path, reference: Path, cases=None) -> list[Path]:
    """Refresh the reference set from a run's artifacts (reviewed like code).

    The source must be a complete, verified run (``verify_source``), and the two folders must not
    overlap (the reference may be the source's own ``reference/`` sub-folder, which no stage
    writes). Holding the source's run lock, copies every file of the run (``_reference_files``),
    writes a digest beside every archive, and removes only reference files that an earlier
    ``reference`` wrote (listed in the reference's previous manifest, or a digest beside an archive
    listed there) and this run no longer writes. Nothing else in the folder is touched, and the
    tolerance file stays. ``cases`` is accepted for the old call signature and ignored.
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
        verify_source(artifacts)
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


def png_bytes_of(array: np.ndarray) -> bytes:
    """PNG bytes of an RGBA uint8 array (tests build deliberate figure changes with it)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()
