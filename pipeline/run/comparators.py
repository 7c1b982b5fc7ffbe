"""One comparison per kind of artifact: a fresh file against its reference, within its tolerance section.

Tables (``compare_table``), certificates (``compare_json``), text with its numbers cut out
(``compare_text``: markdown, HTML, SVG), images (``compare_png``, ``compare_svg_via_png``) and the
archive's digest (``compare_digest``). Each returns ``Mismatch`` rows and notes what it compared
(``tolerance.note``); which file goes to which comparison is ``compare.compare_file``'s.
"""
from __future__ import annotations

import fnmatch
import io
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

from .tolerance import Mismatch, note, note_share, within


VOLATILE = re.compile(r"<!-- volatile -->.*?<!-- /volatile -->", re.S)


#: A number token: not glued to a word (``case1``, ``C12``, ``fig3_x``, hex ids stay text, compared exactly).
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d{1,3})?(?!\w|\.\w)")


#: matplotlib SVG ids that hash the content they name (clip paths, markers): renumbered before comparing.
SVG_HASH_ID = re.compile(r"\b[pm][0-9a-f]{10}\b")


#: Mean |channel difference| (0-255) of a PNG beyond which it changed as a whole (``[png]`` may set
#: ``max_mean_difference``): solver round-off moves a few edge pixels, ~0.01 on average.
MAX_MEAN_DIFFERENCE = 1.0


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
                    if not within(fv, rv, atol, rtol, f"{topic} {sig} {stat} samples {k * w}-{k * w + w - 1}"):
                        out.append(Mismatch(name, topic, f"{sig} {stat} samples {k * w}-{k * w + w - 1}",
                                            f"{fv:.10g}", f"{rv:.10g}", f"{atol + rtol * abs(rv):.3g}"))
        for sig in fd["signals"].keys() - rd["signals"].keys():
            out.append(Mismatch(name, topic, sig, "present", "missing", "absent"))
    for topic in fresh.keys() - ref.keys():
        out.append(Mismatch(name, topic, "topic", "present", "missing", "absent"))
    return out


def _is_float(s: pd.Series) -> bool:
    return pd.api.types.is_float_dtype(s)


def _text(s: pd.Series) -> np.ndarray:
    """Cells as strings, a missing cell as "" (pandas' str dtype keeps NaN through astype(str))."""
    return np.array(["" if pd.isna(v) else str(v) for v in s], dtype=object)


def _numbers(s: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    """A column's cells as floats, and where a cell is not a number (NaN there). A float column
    beside a text one (a CSV cell "abc" where the other side has numbers) is compared cell by cell:
    each cell that does not read as a number is a mismatch of its own, not a ValueError."""
    try:
        return s.to_numpy(dtype=float), np.zeros(len(s), dtype=bool)
    except (ValueError, TypeError, OverflowError):
        pass
    vals = np.full(len(s), np.nan)
    bad = np.zeros(len(s), dtype=bool)
    for i, v in enumerate(s):
        if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)) or (isinstance(v, str) and not v.strip()):
            continue                             # a missing cell, as pandas reads an empty one
        try:
            vals[i] = float(v)
        except OverflowError:                    # an integer beyond the float range
            vals[i] = math.inf if v > 0 else -math.inf
        except (ValueError, TypeError):
            bad[i] = True
    return vals, bad


def _shown(s: pd.Series, values: np.ndarray, bad: np.ndarray, i: int) -> str:
    return str(s.iloc[i])[:60] if bad[i] else f"{values[i]:.10g}"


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
    fixed = tol.get("fixed")
    fixed_rows = (np.isin(_text(ref[fixed["by"]]), fixed["values"])
                  if fixed and fixed["by"] in ref.columns else None)
    for col in ref.columns:
        if col in ignore:
            continue
        a, b = fresh[col], ref[col]
        ct = tol.get("columns", {}).get(col, default)
        if _is_float(b) or _is_float(a):
            (av, abad), (bv, bbad) = _numbers(a), _numbers(b)
            text = abad | bbad                   # a cell that is no number, on either side
            # equal (incl. the same infinity, e.g. an unstable loop's H-inf norm) or both missing
            same = ((av == bv) | (np.isnan(av) & np.isnan(bv))) & ~text
            atol = np.full(len(bv), float(ct["atol"]))
            rtol = np.full(len(bv), float(ct["rtol"]))
            if group is not None and col not in tol.get("columns", {}):
                # a tidy table's rows hold different quantities (``by`` names the column that says
                # which): each its own tolerance, ``rows`` keyed by that column's value
                for g, gt in rows.items():
                    m = group == g
                    atol[m], rtol[m] = gt["atol"], gt["rtol"]
            if fixed_rows is not None:
                # rows no floating-point path may move (the printed gains and their exact simulation):
                # their own pair in every numeric column, whatever the quantity's design spread
                atol[fixed_rows], rtol[fixed_rows] = fixed["atol"], fixed["rtol"]
            lim = atol + rtol * np.abs(bv)
            with np.errstate(invalid="ignore", divide="ignore"):
                bad = ~same & ~(np.isfinite(av) & np.isfinite(bv) & (np.abs(av - bv) <= lim) & ~text)
                rel = np.where(same, 0.0, np.where(np.isfinite(av) & np.isfinite(bv) & ~text,
                                                   np.abs(av - bv) / np.maximum(np.abs(av), np.abs(bv)), np.inf))
            if len(rel):
                k = int(np.argmax(rel))
                note(len(rel), float(rel[k]), f"row {k + 2} {col}")
            for i in np.flatnonzero(bad):
                out.append(Mismatch(name, f"row {i + 2}", col, _shown(a, av, abad, i), _shown(b, bv, bbad, i),
                                    "a number" if text[i] else f"{lim[i]:.3g}"))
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
            if not within(_float(fv), _float(rv), ka, kr, p):
                out.append(Mismatch(name, p, "value", f"{fv:.10g}", f"{rv:.10g}", f"{ka + kr * abs(rv):.3g}"))
        else:
            differ = fv != rv or type(fv) is not type(rv)
            if differ and isinstance(fv, str) and isinstance(rv, str):
                differ = not text_within(fv, rv, ka, kr, tol.get("equivalent"))
            note(1, float(differ), p)
            if differ:
                out.append(Mismatch(name, p, "value", str(fv)[:60], str(rv)[:60], "equal"))
    return out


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
        if not within(fv, rv, atol + unit, rtol, f"line {line}"):
            out.append(Mismatch(name, f"line {line}", "number", f"{fv:.10g}", f"{rv:.10g}",
                                f"{atol + unit + rtol * abs(rv):.3g}"))
    return out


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
    note_share(differ, "share of pixels changed")
    if differ > frac:
        ys, xs = np.nonzero(bad)
        out.append(Mismatch(name, f"image, pixels x {xs.min()}-{xs.max()}, y {ys.min()}-{ys.max()}",
                            f"pixels off by > {thr}", f"{differ:.3%}", "0", f"{frac:.3%}"))
    if mean > mean_lim:
        out.append(Mismatch(name, "image", "mean channel difference (after a 1-pixel shift)", f"{mean:.3g}", "0",
                            f"{mean_lim:g}"))
    return out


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


def png_bytes_of(array: np.ndarray) -> bytes:
    """PNG bytes of an RGBA uint8 array (tests build deliberate figure changes with it)."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(array.astype(np.uint8)).save(buf, format="PNG")
    return buf.getvalue()


#: A table the report renders verbatim from a CSV that ``compare`` checks on its own, with that file's
#: tolerances (report.py ``copy_of``): masked here, its name kept. Measured why: Appendix C renders
#: formulations.csv, whose boundary-optimum rows move by up to 12x across floating-point paths, and
#: one tolerance for every number of report.md had to be rtol 40 to cover them.
COPY = re.compile(r"(<!-- copy of [^>]*-->).*?<!-- /copy -->", re.S)


#: An image embedded in the self-contained HTML report: the same bytes as the figure's PNG, which is
#: compared as an image (a base64 payload compared as text fails on any pixel).
_DATA_URI = re.compile(r"data:image/[a-z+.-]+;base64,[A-Za-z0-9+/=]+")
