"""What a comparison may let differ, and the record of what did.

``tolerances.toml`` is read and validated here (``load_tolerances``); a file's section is looked up by
name (``section``); ``within`` is the one test of a fresh number against its reference, and every
comparison reports a ``Mismatch`` row and feeds the per-file statistics (``note``, ``Collect``)
that ``make compare`` prints.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..infra.errors import InputError

TOLERANCES = "tolerances.toml"


@dataclass(frozen=True)
class Mismatch:
    file: str
    where: str
    quantity: str
    fresh: str
    reference: str
    limit: str


#: Keys that hold numbers, with their least allowed value (``window``, ``max_rows_off``: integers).
_NUMERIC_KEYS = {"atol": 0.0, "rtol": 0.0, "channel_threshold": 0.0, "max_fraction": 0.0,
                 "max_mean_difference": 0.0, "window": 1, "max_rows_off": 0}
_INTEGER_KEYS = ("window", "max_rows_off")

#: The schema, from how ``comparators`` reads each key. A section of a file (tables, certificates,
#: text, figures; one section may serve several kinds: ``[default]``, a stem's first token) may hold:
#: ``atol``/``rtol`` (JSON leaves, text numbers), ``default``/``columns``/``rows`` (a table's
#: tolerance pairs: ``compare_table`` indexes both ``atol`` and ``rtol`` of each), ``by`` (the
#: column whose value picks ``rows``), ``keys`` (a certificate's top-level key -> pair; either part
#: may be left to the section's), ``ignore`` (column names or globs), ``equivalent`` (classes of
#: words), ``via`` (an SVG through its PNG twin), ``max_rows_off`` (rows of a sampled table that may
#: differ), and a PNG's ``channel_threshold``, ``max_fraction``, ``max_mean_difference``. ``[archive]``
#: holds the archive digest's ``atol``, ``rtol``, ``window`` and ``signals`` (signal -> pair).
SECTION_KEYS = frozenset({"atol", "rtol", "default", "columns", "rows", "by", "keys", "ignore", "equivalent",
                          "via", "max_rows_off", "channel_threshold", "max_fraction", "max_mean_difference",
                          "fixed"})
#: ``fixed``: the rows of a table that no floating-point path may move (a fixed input, or an exact
#: computation from one: the printed gains and their simulation), compared with their own pair in
#: every numeric column: ``{ by = column, values = [...], atol = ..., rtol = ... }``.
FIXED_KEYS = ("by", "values", "atol", "rtol")
ARCHIVE_KEYS = frozenset({"atol", "rtol", "window", "signals"})
#: Sections that name no file: the fallback of every file, and the archives' digests.
SPECIAL_SECTIONS = ("default", "archive")
_PAIR = ("atol", "rtol")
#: Tables of name -> tolerance pair: (does each entry need both atol and rtol, what the names are).
_PAIR_TABLES = {"columns": (True, "column name"), "rows": (True, "value of the `by` column"),
                "keys": (False, "top-level key"), "signals": (False, "signal name")}


def load_tolerances(path: Path, files=None) -> dict:
    """The tolerance file, validated as a whole before anything is compared: a file that does not
    parse, a key no comparison reads (``rtoll``), a value of the wrong shape (``columns = 5``, a
    ``rows`` entry without ``atol``), or a tolerance that is not a finite number >= its least value
    is an InputError naming the key (exit 2). ``files``: the reference set's files (relative paths);
    when given, every section must name one of them (by name, stem, the stem's first ``_`` token or
    suffix, as ``section`` looks them up) or be ``[default]`` / ``[archive]``: a misspelled section
    (``["metric.csv"]``) would silently leave its file to ``[default]``."""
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
    _check_file(path, tol)
    if files is not None:
        _check_sections(path, tol, files)
    return tol


def _check_file(path: Path, tol: dict) -> None:
    for key, v in tol.items():
        if key == "equivalent":
            _check_value(path, key, v, key)
        elif isinstance(v, dict):
            _check_section(path, key, v)
        else:
            raise InputError(path, key, "unknown key at the top level (the file holds `equivalent` and "
                                        "sections; a tolerance belongs in a section such as [default])")


def _check_section(path: Path, name: str, sec: dict) -> None:
    allowed = ARCHIVE_KEYS if name == "archive" else SECTION_KEYS
    for key, v in sec.items():
        fld = f"{name}.{key}"
        if key not in allowed:
            if key in ARCHIVE_KEYS:
                raise InputError(path, fld, f"only [archive] reads `{key}` (the archive digest's); remove it here")
            raise InputError(path, fld, f"unknown key{_did_you_mean(key, allowed)} (a section holds: "
                                        f"{', '.join(sorted(allowed))})")
        _check_value(path, key, v, fld)
    if "rows" in sec and "by" not in sec:
        raise InputError(path, f"{name}.rows", "needs `by`, the column whose value picks the row's tolerance")


def _check_value(path: Path, key: str, v, fld: str) -> None:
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
    elif key == "default":
        _check_pair(path, v, fld, required=True)
    elif key == "fixed":
        if not isinstance(v, dict):
            raise InputError(path, fld, "must be a table { by = column, values = [...], atol = ..., rtol = ... }")
        for k in v:
            if k not in FIXED_KEYS:
                raise InputError(path, f"{fld}.{k}", f"unknown key{_did_you_mean(k, FIXED_KEYS)} (fixed holds "
                                                     f"{', '.join(FIXED_KEYS)})")
        for k in FIXED_KEYS:
            if k not in v:
                raise InputError(path, f"{fld}.{k}", "missing (fixed needs by, values, atol and rtol)")
        if not isinstance(v["by"], str) or not v["by"]:
            raise InputError(path, f"{fld}.by", "must be a column name")
        if not isinstance(v["values"], list) or not v["values"] or not all(isinstance(x, str) and x for x in v["values"]):
            raise InputError(path, f"{fld}.values", "must be a non-empty array of the `by` column's values")
        _check_pair(path, {"atol": v["atol"], "rtol": v["rtol"]}, fld, required=True)
    elif key in _PAIR_TABLES:
        required, what = _PAIR_TABLES[key]
        if not isinstance(v, dict):
            raise InputError(path, fld, f"must be a table of {what} -> {{ atol = ..., rtol = ... }}, "
                                        f"got {str(v)[:40]!r}")
        for name, pair in v.items():
            _check_pair(path, pair, f"{fld}.{name}", required)
    elif key in _NUMERIC_KEYS:
        _check_number(path, key, v, fld)


def _check_pair(path: Path, v, fld: str, required: bool) -> None:
    """``{ atol = ..., rtol = ... }``: nothing else; both parts when ``required`` (a table's)."""
    if not isinstance(v, dict):
        raise InputError(path, fld, f"must be a table {{ atol = ..., rtol = ... }}, got {str(v)[:40]!r}")
    for key, x in v.items():
        if key not in _PAIR:
            raise InputError(path, f"{fld}.{key}", f"unknown key{_did_you_mean(key, _PAIR)} (a tolerance "
                                                   f"holds atol and rtol)")
        _check_number(path, key, x, f"{fld}.{key}")
    for key in _PAIR:
        if required and key not in v:
            raise InputError(path, f"{fld}.{key}", "missing (a table's tolerance needs both atol and rtol)")


def _check_number(path: Path, key: str, v, fld: str) -> None:
    least = _NUMERIC_KEYS[key]
    integer = key in _INTEGER_KEYS
    ok = (not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v >= least
          and (not integer or isinstance(v, int)))
    if not ok:
        kind = f"an integer >= {least:g}" if integer else f"a finite number >= {least:g}"
        raise InputError(path, fld, f"must be {kind}, got {str(v)[:40]!r}")


def _did_you_mean(word: str, choices) -> str:
    import difflib

    near = difflib.get_close_matches(word, sorted(choices), n=1, cutoff=0.75)
    return f" (did you mean {near[0]!r}?)" if near else ""


def section_names(files) -> set[str]:
    """The section names that pick a file of ``files`` (``section``'s lookup order)."""
    out = set()
    for rel in files:
        p = Path(rel)
        out |= {p.name, p.stem, p.stem.split("_")[0], p.suffix.lstrip(".").lower()}
    out.discard("")
    return out


def _check_sections(path: Path, tol: dict, files) -> None:
    names = section_names(files)
    for key, v in tol.items():
        if isinstance(v, dict) and key not in SPECIAL_SECTIONS and key not in names:
            raise InputError(path, key, f"section names no file the reference set holds"
                                        f"{_did_you_mean(key, names)} (a section is a file's name, its stem, "
                                        f"the stem's first `_` token or its suffix, or [default] or [archive])")


def section(tol: dict, name: str) -> dict:
    """The tolerance section of a file: its name (``["fronts.csv"]``), else its stem, else the stem's
    first ``_`` token, else its suffix (``md``, ``html``, ``svg``, ``png``, ...), else ``default``."""
    p = Path(name)
    for k in (p.name, p.stem, p.stem.split("_")[0], p.suffix.lstrip(".").lower()):
        if k in tol and isinstance(tol[k], dict):
            return tol[k]
    return tol.get("default", {})


def within(fv: float, rv: float, atol: float, rtol: float, where: str = "") -> bool:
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


class Collect:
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


def note_share(share: float, where: str) -> None:
    """Record a share (0-1, e.g. of the pixels changed) as the current file's worst difference
    when it exceeds it, without counting a quantity (an image is one comparison, ``note``d apart)."""
    if _STATS is None:
        return
    st = _STATS.setdefault(_CURRENT[0], FileStats())
    if share > st.worst:
        st.worst, st.where = share, where
