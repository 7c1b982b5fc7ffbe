"""How much the artifacts move with the floating-point path alone: ``make spread``.

Regenerates every artifact under each numerical path of ``PATHS`` (the same code, inputs and lock
file; only the BLAS core type OpenBLAS dispatches to, which reaches Clarabel through scipy's BLAS,
or Clarabel's own linear solver, differ), each a cold ``python -m pipeline reproduce`` in a fresh
folder, in its own process, with no shared solve memo. Then, for every file of the run, against the
first path, grouped as ``make compare`` groups its tolerances (a CSV column, per value of a tidy
table's descriptor column ``BY``; a certificate's top-level key; an archive digest's signal and
statistic; a text file's numbers, beyond the one unit of their last digit compare allows; a PNG by
compare's own measure, the share of pixels off after a one-pixel shift): the largest absolute and
relative difference, the (atol, rtol) that cover every entry (``fit``), and, for text, statuses
and verdicts, how many entries differ at all (no tolerance covers those).

Writes ``bench/results/spread.csv`` and ``spread.txt`` (the same, printed) and
``spread_tolerances.toml``: the tolerances that follow (``FACTOR`` x the fit, at least ``LEAST``),
one section per file name, in tolerances.toml's syntax (``toml_sections``). ``artifacts/reference/tolerances.toml`` cites it: every tolerance is
at least 3x the spread measured here, and no looser than it needs to be.

Run: ``python bench/spread.py [--keep DIR] [--paths default,sandybridge,...]``; about one cold
reproduce per path (several minutes each on this 2-core machine); with ``--keep`` a path whose
run is complete in DIR is not run again.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402


from pipeline.run import tolerance

from pipeline.run import comparators
from pipeline.infra import schema  # noqa: E402

RESULTS = ROOT / "bench" / "results"
#: name -> extra environment of that path.
PATHS = {
    "default": {},
    "sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "qdldl": {"LFC_DIRECT_SOLVE_METHOD": "qdldl"},
}
#: Entries smaller than this (in both runs) do not count for the relative spread (round-off zeros).
FLOOR = 1e-12
COLUMNS = ["file", "column", "group", "n", "max_abs", "max_rel", "atol_fit", "rtol_fit", "text_differ", "where"]


def reproduce(path: str, out: Path) -> float:
    env = dict(os.environ, **PATHS[path])
    env.pop("LFC_SOLVE_MEMO_DIR", None)
    env["LFC_PROGRESS"] = "0"
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "pipeline", "reproduce", "--out", str(out)], cwd=ROOT, env=env,
                       capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"spread: the {path} run failed (exit {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return time.perf_counter() - t0


def _numbers(a, b) -> tuple[np.ndarray, np.ndarray]:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ok = np.isfinite(a) & np.isfinite(b)
    return a[ok], b[ok]


def _spread(a: np.ndarray, b: np.ndarray) -> tuple[float, float, int]:
    """(max |a - b|, max relative, index of the relative max)."""
    if not a.size:
        return 0.0, 0.0, -1
    d = np.abs(a - b)
    scale = np.maximum(np.abs(a), np.abs(b))
    rel = np.where(scale >= FLOOR, d / np.where(scale > 0, scale, 1.0), 0.0)
    k = int(np.argmax(rel))
    return float(d.max()), float(rel[k]), k


#: Fractions of a group's largest |reference| below which entries get the group's absolute
#: tolerance, the others its relative one; ``fit`` takes the one that allows the least.
SMALL = (1e-3, 1e-2, 3e-2, 1e-1)
#: Every proposed tolerance is this multiple of the fitted spread (tolerances.toml: "at least 3x").
FACTOR = 3.0
#: A quantity that did not move on any path still gets this (float round-off on another CPU).
LEAST = {"atol": 1e-12, "rtol": 1e-9}
#: Words that compare as equal (tolerances.toml's top-level ``equivalent``, read from the reference's).
EQUIVALENT = tolerance.load_tolerances(ROOT / "artifacts" / "reference" / "tolerances.toml").get("equivalent", [])
#: Certificate leaves compare does not compare (tolerances.toml's ``ignore`` of the certificates):
#: wall and solve times, provenance, and Clarabel's iteration counts (advice, like its status word:
#: they move by a few iterations across paths while every acceptance decision stays the same), and
#: the true-loop analysis's probe count (how many SDPs its bracketing search solved: 2 on one path, 3 on
#: Sandybridge for the same answer).
JSON_IGNORE = ["*time*", "provenance", "iterations", "probes"]
#: Tables of a sampled study (one row per random draw) whose rows at a threshold may change class
#: (``max_rows_off``); their summaries are compared in full. No other table gets that allowance.
SAMPLED = ("robustness_draws.csv",)
#: Descriptor columns of tidy tables: the rows of one value of it hold one quantity (``by`` in
#: tolerances.toml), so they get a tolerance of their own.
BY = ("metric", "check", "matrix", "signal", "quantity")


def fit(ref: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """(atol, rtol) that cover every |d| <= atol + rtol |ref| of a group exactly: entries with |ref|
    below a fraction s of the group's largest by the absolute part, the others by the relative one,
    s the one of ``SMALL`` whose pair allows the least in total (sum of atol + rtol |ref|): a gain
    matrix's mid-size entries that an LMI leaves loose (measured: L1 entries near 1e-3 of the
    largest change sign across paths) go to the absolute part instead of making rtol ~1."""
    ref, d = np.abs(np.asarray(ref, float)), np.abs(np.asarray(d, float))
    ok = np.isfinite(ref) & np.isfinite(d)
    ref, d = ref[ok], d[ok]
    if not ref.size:
        return 0.0, 0.0
    best = None
    for frac in SMALL:
        small = (ref < frac * ref.max()) | (ref == 0)
        atol = float(d[small].max()) if small.any() else 0.0
        rtol = float((d[~small] / ref[~small]).max()) if (~small).any() else 0.0
        cost = atol * ref.size + rtol * float(ref.sum())
        if best is None or cost < best[0]:
            best = (cost, atol, rtol)
    return best[1], best[2]


def _g(store: dict, key: tuple, ref, d, where: str = "") -> None:
    e = store.setdefault(key, {"ref": [], "d": [], "where": where, "texts": 0, "n_text": 0})
    e["ref"].append(np.asarray(ref, float).ravel())
    e["d"].append(np.asarray(d, float).ravel())


def _t(store: dict, key: tuple, differ: int, n: int, where: str = "") -> None:
    e = store.setdefault(key, {"ref": [], "d": [], "where": "", "texts": 0, "n_text": 0})
    e["texts"] += int(differ)
    e["n_text"] += int(n)
    if differ and not e["where"]:
        e["where"] = where


def table_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    a, b = pd.read_csv(fa), pd.read_csv(fb)
    tab = schema.TABLES.get(fa.name)
    key = [k for k in (tab.key if tab is not None else ()) if k in a.columns and k in b.columns]
    name = fa.name
    if len(a) == len(b):
        # row by row, as ``compare`` does (a key merge pairs missing keys with each other)
        m = a.join(b.add_suffix("__b"))
    elif key:
        m = a.merge(b, on=key, how="inner", suffixes=("", "__b"))
    else:
        _t(store, (name, "(rows)", ""), 1, 1, f"{rel}: {len(a)} vs {len(b)} rows, no key to align")
        return
    by = next((c for c in BY if c in (key or a.columns)), None)
    rows_off = np.zeros(len(m), dtype=bool)     # rows with a value finite on one path only (max_rows_off)
    for c in a.columns:
        if c not in key and f"{c}__b" in m and pd.api.types.is_numeric_dtype(a[c]):
            x, y = m[c].to_numpy(float), m[f"{c}__b"].to_numpy(float)
            rows_off |= (np.isfinite(x) != np.isfinite(y)) | (np.isnan(x) != np.isnan(y))
    for c in a.columns:
        if c in key or f"{c}__b" not in m:
            continue
        if not pd.api.types.is_numeric_dtype(a[c]):
            # as compare does: the words exactly (up to EQUIVALENT), the numbers in them to a tolerance
            ta, tb = comparators._text(m[c]), comparators._text(m[f"{c}__b"])
            words, xs, ds, first = 0, [], [], None
            for i in np.flatnonzero(ta != tb):
                sa, na = comparators.split_numbers(comparators.canon(ta[i], EQUIVALENT))
                sb, nb = comparators.split_numbers(comparators.canon(tb[i], EQUIVALENT))
                if sa != sb:
                    words += 1
                    first = i if first is None else first
                    continue
                for (_, x, unit), (_, y, _) in zip(na, nb):      # the reference's unit, as compare
                    xs.append(x)
                    ds.append(max(abs(x - y) - unit, 0.0))
            where = rel
            if first is not None and key:
                where = f"{rel}: " + ", ".join(f"{kk}={m[kk].iloc[first]}" for kk in key)
            _t(store, (name, c, ""), words, len(m), where)
            if xs:
                _g(store, (name, c, "(numbers in text)"), xs, ds, rel)
            continue
        x_all, y_all = m[c].to_numpy(float), m[f"{c}__b"].to_numpy(float)
        if np.isin(x_all[np.isfinite(x_all)], (0.0, 1.0)).all() and np.isin(y_all[np.isfinite(y_all)], (0.0, 1.0)).all():
            # a flag (stable, certified, inside): a flip is a row that changed class, not a size
            flip = np.isfinite(x_all) & np.isfinite(y_all) & (x_all != y_all)
            rows_off |= flip
            _t(store, (name, c, ""), int(flip.sum()), len(m), rel)
            continue
        groups = m.groupby(by, sort=False) if by is not None and by != c else [("", m)]
        for g, sub in groups:
            x, y = sub[c].to_numpy(float), sub[f"{c}__b"].to_numpy(float)
            same_inf = (x == y)
            ok = np.isfinite(x) & np.isfinite(y)
            # an infinity on one side only (an unstable loop on one path): a difference no tolerance covers
            one_sided = ~ok & ~same_inf & ~(np.isnan(x) & np.isnan(y))
            _g(store, (name, c, str(g)), x[ok], np.abs(x[ok] - y[ok]), rel)
            if one_sided.any():
                _t(store, (name, c, str(g)), int(one_sided.sum()), len(sub), f"{rel}: inf or nan on one side")
    _t(store, (name, "(rows finite on one path only, or a flag flipped)", ""), int(rows_off.sum()), len(m), rel)


def json_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    la = dict(comparators._leaves(json.loads(fa.read_text())))
    lb = dict(comparators._leaves(json.loads(fb.read_text())))
    name = fa.name
    for k, v in la.items():
        if comparators._ignored(k, JSON_IGNORE):
            continue
        top = comparators._top_key(k)
        w = lb.get(k)
        num = lambda z: isinstance(z, (int, float)) and not isinstance(z, bool)  # noqa: E731
        if num(v) and num(w):
            if math.isfinite(v) and math.isfinite(w):
                _g(store, (name, top, ""), [v], [abs(v - w)], rel)
            elif v != w:
                _t(store, (name, top, "(numbers)"), 1, 1, f"{rel}: {k}")
        elif isinstance(v, str) and isinstance(w, str) and v != w:
            sa, na = comparators.split_numbers(comparators.canon(v, EQUIVALENT))
            sb, nb = comparators.split_numbers(comparators.canon(w, EQUIVALENT))
            leaf = k.rsplit("/", 1)[-1].split("[")[0]
            if sa != sb:
                _t(store, (name, top, f"(text) {leaf}"), 1, 1, f"{rel}: {k}")
            else:
                _g(store, (name, top, ""), [x for _, x, _ in na],
                   [max(abs(x - y) - u, 0.0) for (_, x, u), (_, y, _) in zip(na, nb)], rel)
        else:
            leaf = k.rsplit("/", 1)[-1].split("[")[0]
            _t(store, (name, top, f"(text) {leaf}"), int(v != w or k not in lb), 1, f"{rel}: {k}")
    for k in lb.keys() - la.keys():
        _t(store, (name, comparators._top_key(k), "(keys)"), 1, 1, f"{rel}: {k} only on one path")


def archive_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    da, db = comparators.digest_archive(fa), comparators.digest_archive(fb)
    for topic, dg in da.items():
        if topic not in db:
            _t(store, ("archive", topic, "(topic)"), 1, 1, rel)
            continue
        for name, vals in dg.get("signals", {}).items():
            other = db[topic].get("signals", {}).get(name)
            if other is None:
                continue
            for stat, xs in vals.items():
                ys = other.get(stat, [])
                n = min(len(xs), len(ys))
                x, y = np.asarray(xs[:n], float), np.asarray(ys[:n], float)
                ok = np.isfinite(x) & np.isfinite(y)
                _g(store, ("archive", name, stat), x[ok], np.abs(x[ok] - y[ok]), rel)


def text_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    sa, na = comparators.split_numbers(comparators.canon(comparators.mask_volatile(fa.read_text()), EQUIVALENT))
    sb, nb = comparators.split_numbers(comparators.canon(comparators.mask_volatile(fb.read_text()), EQUIVALENT))
    name = fa.name
    if sa != sb:
        k = next((i for i, (x, y) in enumerate(zip(sa, sb)) if x != y), min(len(sa), len(sb)))
        _t(store, (name, "(text)", ""), 1, 1, f"{rel}: line {k + 1} differs")
        return
    x = np.asarray([v for _, v, _ in na], float)
    y = np.asarray([v for _, v, _ in nb], float)
    unit = np.asarray([u for _, _, u in na], float)       # the reference's (first path's) unit, as compare
    # one unit of the last printed digit is already allowed by compare (a rounding may go either way)
    _g(store, (name, "(numbers)", ""), x, np.maximum(np.abs(x - y) - unit, 0.0), rel)


def png_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    a, b = comparators._decode_png(fa.read_bytes()), comparators._decode_png(fb.read_bytes())
    if a.shape != b.shape:
        _t(store, (fa.name, "(size)", ""), 1, 1, rel)
        return
    diff = np.maximum(comparators._unexplained(a, b), comparators._unexplained(b, a))
    e = store.setdefault((fa.name, "(pixels)", ""), {"ref": [], "d": [], "where": "", "texts": 0, "n_text": 0,
                                                     "fraction": [], "mean": [], "files": []})
    # compare's own measures: the share of pixels off by more than the threshold after a 1-pixel shift,
    # and the mean of that difference
    thr = 64
    e["fraction"].append(float((diff > thr).mean()))
    e["mean"].append(float(diff.mean()))
    e["files"].append(rel)


def file_entries(fa: Path, fb: Path, rel: str, store: dict) -> None:
    suf = fa.suffix
    if suf == ".csv":
        table_entries(fa, fb, rel, store)
    elif suf == ".json" and fa.name != "manifest.json":
        json_entries(fa, fb, rel, store)
    elif suf == ".mcap":
        archive_entries(fa, fb, rel, store)
    elif suf == ".svg" and fa.with_suffix(".png").exists():
        _t(store, (fa.name, "(via the PNG twin)", ""), 0, 1, rel)
    elif suf in (".md", ".html", ".svg"):
        text_entries(fa, fb, rel, store)
    elif suf == ".png":
        png_entries(fa, fb, rel, store)


def spread(runs: dict[str, Path]) -> pd.DataFrame:
    """One row per (file name, column or key or signal, group): over every path against the first and
    both cases, the largest absolute and relative difference, the (atol, rtol) fit that covers every
    entry (``fit``), and for text the number of entries that differ."""
    names = list(runs)
    base = runs[names[0]]
    store: dict[tuple, dict] = {}
    for other in names[1:]:
        for fa in sorted(base.rglob("*")):
            rel = str(fa.relative_to(base))
            fb = runs[other] / rel
            if not fa.is_file() or fa.name.startswith("."):
                continue
            if not fb.exists():
                _t(store, (fa.name, "(file)", ""), 1, 1, f"{rel} missing on {other}")
                continue
            file_entries(fa, fb, rel, store)
    rows = []
    for (name, col, group), e in store.items():
        if "fraction" in e:
            k = int(np.argmax(e["fraction"]))
            rows.append({"file": name, "column": col, "group": group, "n": len(e["fraction"]),
                         "max_abs": float(max(e["mean"])), "max_rel": float(max(e["fraction"])),
                         "atol_fit": math.nan, "rtol_fit": math.nan, "text_differ": 0,
                         "where": f"{e['files'][k]} (max_rel = share of pixels off after a 1-pixel shift, "
                                  f"max_abs = largest mean channel difference)"})
            continue
        ref = np.concatenate(e["ref"]) if e["ref"] else np.zeros(0)
        d = np.concatenate(e["d"]) if e["d"] else np.zeros(0)
        scale = np.maximum(np.abs(ref), FLOOR)
        at, rt = fit(ref, d)
        rows.append({"file": name, "column": col, "group": group, "n": int(ref.size + e["n_text"]),
                     "max_abs": float(d.max()) if d.size else 0.0,
                     "max_rel": float((d / scale)[np.abs(ref) >= FLOOR].max()) if (np.abs(ref) >= FLOOR).any() else 0.0,
                     "atol_fit": at, "rtol_fit": rt, "text_differ": e["texts"], "where": e["where"]})
    out = pd.DataFrame(rows, columns=COLUMNS).sort_values(["file", "column", "group"])
    out["paths"] = f"{names[0]} vs " + ", ".join(names[1:])
    return out


def _up(x: float) -> float:
    """x rounded up to one significant digit (a tolerance a reader can read)."""
    if x <= 0:
        return 0.0
    e = math.floor(math.log10(x))
    return math.ceil(x / 10 ** e) * 10 ** e


def _tol(atol_fit: float, rtol_fit: float) -> dict:
    return {"atol": max(_up(FACTOR * atol_fit), LEAST["atol"]), "rtol": max(_up(FACTOR * rtol_fit), LEAST["rtol"])}


def _fmt(t: dict) -> str:
    return "{ " + ", ".join(f"{k} = {v:g}" for k, v in t.items()) + " }"


def _merge(ts: list[dict]) -> dict:
    return {"atol": max(t["atol"] for t in ts), "rtol": max(t["rtol"] for t in ts)}


#: Rows no floating-point path may move: the printed gains (a fixed input) and what is computed exactly
#: from them (simulation, eigenvalues, the fronts' published point). Their pair is stated, not fitted
#: from a file-wide sample, so a 1 % change in one of them fails (issue 28 item 5). Measured, default vs
#: OPENBLAS_CORETYPE=Sandybridge: gains 0; metrics |diff| <= 1e-11, relative <= 1.4e-9 above 1e-9;
#: eigenvalues |diff| <= 1.3e-13; fronts |diff| <= 1.1e-9, relative <= 2.4e-10.
FIXED_ROWS = {"gains.csv": ("design", 0.0, 1e-12), "metrics.csv": ("design", 1e-9, 1e-7),
              "eigenvalues.csv": ("design", 1e-9, 1e-7), "fronts.csv": ("method", 1e-7, 1e-6)}


def toml_sections(table: pd.DataFrame) -> str:
    """tolerances.toml sections, one per file name, that follow from the table (FACTOR x the fit, at
    least LEAST): a table's numeric columns in ``columns``, a tidy table's value column per row kind
    (``by`` + ``rows``); a certificate's top-level keys in ``keys``; the archive's signals (the
    largest over their statistics) in ``signals``; a text file's numbers; a PNG's share of pixels
    off and mean difference (FACTOR x, at least compare's own defaults). Text that differs beyond
    its numbers gets no tolerance: it is listed in a comment for a reviewer to see."""
    out = [f"# generated by bench/spread.py from {table['paths'].iloc[0]} (bench/results/spread.csv)"]
    fit = table[np.isfinite(table["atol_fit"])]
    for name in sorted(table["file"].unique()):
        t = table[table["file"] == name]
        f = fit[fit["file"] == name]
        lines = [f'\n["{name}"]']
        for _, r in t[t["text_differ"] > 0].iterrows():
            lines.append(f"# differs beyond its numbers: {r['column']} {r['group'] if isinstance(r['group'], str) else ''}"
                         f" {int(r['text_differ'])} of {int(r['n'])} ({r['where']})")
        if name.endswith(".png"):
            px = t[t["column"] == "(pixels)"].iloc[0]
            lines += ["channel_threshold = 64",
                      f"max_fraction = {max(_up(FACTOR * px['max_rel']), 2e-5):g}",
                      f"max_mean_difference = {max(_up(FACTOR * px['max_abs']), 1.0):g}"]
        elif name.endswith(".svg") and (t["column"] == "(via the PNG twin)").any():
            lines.append('via = "png"')
        elif name == "archive":
            sig = {c: _merge([_tol(a, b) for a, b in zip(g["atol_fit"], g["rtol_fit"])]) for c, g in f.groupby("column")}
            lines += [f"atol = {LEAST['atol']:g}", f"rtol = {LEAST['rtol']:g}", "window = 100",
                      "signals = { " + ", ".join(f"{c} = {_fmt(v)}" for c, v in sorted(sig.items())) + " }"]
            lines[0] = "\n[archive]"
        elif name.endswith(".json"):
            keys = {c: _merge([_tol(a, b) for a, b in zip(g["atol_fit"], g["rtol_fit"])]) for c, g in f.groupby("column")}
            lines += [f"atol = {LEAST['atol']:g}", f"rtol = {LEAST['rtol']:g}",
                      "ignore = [" + ", ".join(f'"{x}"' for x in JSON_IGNORE) + "]",
                      "keys = { " + ", ".join(f'"{c}" = {_fmt(v)}' for c, v in sorted(keys.items())) + " }"]
        elif name.endswith((".md", ".html", ".svg")):
            tt = _merge([_tol(a, b) for a, b in zip(f["atol_fit"], f["rtol_fit"])]) if len(f) else _tol(0, 0)
            lines += [f"atol = {tt['atol']:g}", f"rtol = {tt['rtol']:g}"]
        elif name.endswith(".csv"):
            cols, rows = {}, {}
            for (c, g), gr in f.groupby(["column", "group"], dropna=False):
                if str(c).startswith("("):          # bookkeeping rows (max_rows_off), not a column
                    continue
                tt = _tol(gr["atol_fit"].max(), gr["rtol_fit"].max())
                g = "" if (isinstance(g, float) and np.isnan(g)) else str(g)
                if c == "value" and g and g != "(numbers in text)":
                    rows[g] = tt
                else:
                    cols[c] = _merge([cols[c], tt]) if c in cols else tt
            lines.append(f"default = {_fmt(dict(LEAST))}")     # every measured column is listed
            if name in FIXED_ROWS:
                by, atol, rtol = FIXED_ROWS[name]
                lines.append("# the printed gains' rows: stated, not fitted (bench/spread.py FIXED_ROWS)")
                lines.append(f'fixed = {{ by = "{by}", values = ["published"], atol = {atol!r}, rtol = {rtol!r} }}')
            if cols:
                lines.append("columns = { " + ", ".join(f'"{c}" = {_fmt(v)}' for c, v in sorted(cols.items())) + " }")
            if rows:
                lines.append(f'by = "{_by_of(name)}"')
                lines.append("rows = { " + ", ".join(f'"{g}" = {_fmt(v)}' for g, v in sorted(rows.items())) + " }")
            off = t[t["column"] == "(rows finite on one path only, or a flag flipped)"]
            if len(off) and off["text_differ"].iloc[0] > 0 and name in SAMPLED:
                lines.append(f"max_rows_off = {int(math.ceil(FACTOR * off['text_differ'].iloc[0]))}")
        out += lines
    return "\n".join(out) + "\n"


def _by_of(name: str) -> str:
    """A tidy table's descriptor column: the first of ``BY`` among its schema key's columns (the
    column ``table_entries`` grouped it by)."""
    tab = schema.TABLES.get(name)
    return next((b for b in BY if tab is not None and b in tab.key), "metric")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default=",".join(PATHS), help="comma-separated names of PATHS (the first is the base)")
    ap.add_argument("--keep", default=None, help="folder to keep the runs in (default: a temporary one, removed)")
    args = ap.parse_args(argv)
    names = [p.strip() for p in args.paths.split(",") if p.strip()]
    unknown = [p for p in names if p not in PATHS]
    if unknown or len(names) < 2:
        raise SystemExit(f"spread: --paths needs at least two of {', '.join(PATHS)}; got {args.paths!r}")
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="lfc-spread-"))
    root.mkdir(parents=True, exist_ok=True)
    runs = {}
    try:
        for p in names:
            out = root / p
            if not (out / "manifest.json").exists():
                secs = reproduce(p, out)
                print(f"spread: {p} run {secs:.1f} s", flush=True)
            runs[p] = out
        table = spread(runs)
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    from pipeline.infra.artifacts import write_bytes

    write_bytes(RESULTS / "spread.csv", table.to_csv(index=False).encode())
    with pd.option_context("display.width", 250, "display.max_rows", 100_000, "display.max_colwidth", 70):
        text = table.drop(columns=["paths"]).to_string(index=False)
    write_bytes(RESULTS / "spread.txt", (f"paths: {', '.join(names)}\n" + text + "\n").encode())
    write_bytes(RESULTS / "spread_tolerances.toml", toml_sections(table).encode())
    moved = table[(table["max_rel"] > 0) | (table["text_differ"] > 0)]
    print(f"spread: {len(table)} quantities, {len(moved)} moved on some path; "
          f"{int((table['text_differ'] > 0).sum())} with text that differs; bench/results/spread.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
