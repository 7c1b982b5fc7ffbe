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
