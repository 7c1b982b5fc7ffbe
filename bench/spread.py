"""How much the artifacts move with the floating-point path alone: ``make spread``.

Regenerates every artifact under each numerical path of ``PATHS`` (the same code, inputs and lock
file; only the BLAS core type OpenBLAS dispatches to, which reaches Clarabel through scipy's BLAS,
or Clarabel's own linear solver, differ), each a cold ``python -m pipeline reproduce`` in a fresh
folder, in its own process, with no shared solve memo. Then, for every file of the reference set
and every numeric column (CSV), key (JSON certificate), signal (the archive's digest) or number
(text), the largest difference between any path and the first, absolute and relative
(|a - b| / max(|a|, |b|), over entries with max(|a|, |b|) >= ``FLOOR``), and where it is.

Writes ``bench/results/spread.csv`` (file, section, column, n, max_abs, max_rel, where, paths) and
``spread.txt`` (the same, printed). ``artifacts/reference/tolerances.toml`` cites it: every
tolerance is at least 3x the spread measured here, and no looser than it needs to be.

Run: ``python bench/spread.py [--keep DIR] [--paths default,sandybridge,...]``; about one cold
reproduce per path (several minutes each on this 2-core machine).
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

from pipeline import compare, schema  # noqa: E402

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
COLUMNS = ["file", "section", "column", "n", "max_abs", "max_rel", "where", "paths"]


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


def table_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    a, b = pd.read_csv(fa), pd.read_csv(fb)
    tab = schema.TABLES.get(fa.name)
    key = [k for k in (tab.key if tab is not None else ()) if k in a.columns and k in b.columns]
    if key:
        m = a.merge(b, on=key, how="inner", suffixes=("", "__b"))
    elif len(a) == len(b):
        m = a.join(b, rsuffix="__b")
    else:
        return [{"file": rel, "section": "", "column": "(rows)", "n": 0, "max_abs": math.nan, "max_rel": math.nan,
                 "where": f"{len(a)} vs {len(b)} rows, no key to align", "paths": ""}]
    out = []
    for c in a.columns:
        if c in key or f"{c}__b" not in m or not pd.api.types.is_numeric_dtype(a[c]):
            continue
        x, y = _numbers(m[c], m[f"{c}__b"])
        ab, rl, k = _spread(x, y)
        where = ""
        if k >= 0 and key:
            row = m[np.isfinite(m[c].astype(float)) & np.isfinite(m[f"{c}__b"].astype(float))].iloc[k]
            where = ", ".join(f"{kk}={row[kk]}" for kk in key)
        out.append({"file": rel, "section": "", "column": c, "n": int(x.size), "max_abs": ab, "max_rel": rl,
                    "where": where})
    return out


def json_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    la = dict(compare._leaves(json.loads(fa.read_text())))
    lb = dict(compare._leaves(json.loads(fb.read_text())))
    groups: dict[str, list[tuple[str, float, float]]] = {}
    for k, v in la.items():
        w = lb.get(k)
        if isinstance(v, bool) or isinstance(w, bool) or not isinstance(v, (int, float)) or not isinstance(w, (int, float)):
            continue
        top = k.strip("/").split("/")[0].split("[")[0]
        groups.setdefault(top, []).append((k, float(v), float(w)))
    out = []
    for top, items in groups.items():
        x, y = _numbers([v for _, v, _ in items], [w for _, _, w in items])
        ab, rl, k = _spread(x, y)
        out.append({"file": rel, "section": "json", "column": top, "n": int(x.size), "max_abs": ab, "max_rel": rl,
                    "where": items[k][0] if k >= 0 else ""})
    return out


def archive_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    da, db = compare.digest_archive(fa), compare.digest_archive(fb)
    out = []
    sigs: dict[str, tuple[list, list]] = {}
    for topic, dg in da.items():
        if topic not in db:
            continue
        for name, vals in dg.get("signals", {}).items():
            other = db[topic].get("signals", {}).get(name)
            if other is None:
                continue
            for stat in ("min", "max", "mean"):
                xa, xb = sigs.setdefault(name, ([], []))
                n = min(len(vals[stat]), len(other[stat]))
                xa += vals[stat][:n]
                xb += other[stat][:n]
    for name, (xa, xb) in sigs.items():
        x, y = _numbers(xa, xb)
        ab, rl, _ = _spread(x, y)
        out.append({"file": rel, "section": "archive digest", "column": name, "n": int(x.size), "max_abs": ab,
                    "max_rel": rl, "where": ""})
    return out


def text_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    _, na = compare.split_numbers(compare.mask_volatile(fa.read_text()))
    _, nb = compare.split_numbers(compare.mask_volatile(fb.read_text()))
    if len(na) != len(nb):
        return [{"file": rel, "section": "text", "column": "(numbers)", "n": 0, "max_abs": math.nan,
                 "max_rel": math.nan, "where": f"{len(na)} vs {len(nb)} numbers: the text differs", "paths": ""}]
    x, y = _numbers([v for _, v, _ in na], [v for _, v, _ in nb])
    ab, rl, _ = _spread(x, y)
    return [{"file": rel, "section": "text", "column": "(numbers)", "n": int(x.size), "max_abs": ab, "max_rel": rl,
             "where": ""}]


def png_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    from PIL import Image

    a = np.asarray(Image.open(fa).convert("RGB"), dtype=int)
    b = np.asarray(Image.open(fb).convert("RGB"), dtype=int)
    if a.shape != b.shape:
        return [{"file": rel, "section": "png", "column": "(pixels)", "n": 0, "max_abs": math.nan, "max_rel": math.nan,
                 "where": f"shape {a.shape} vs {b.shape}", "paths": ""}]
    d = np.abs(a - b).max(axis=2)
    return [{"file": rel, "section": "png", "column": "(pixels)", "n": int(d.size), "max_abs": float(d.max()),
             "max_rel": float(np.count_nonzero(d > 0) / d.size), "where": "max_rel = fraction of pixels changed"}]


def file_spread(fa: Path, fb: Path, rel: str) -> list[dict]:
    suf = fa.suffix
    if suf == ".csv":
        return table_spread(fa, fb, rel)
    if suf == ".json" and fa.name != "manifest.json":
        return json_spread(fa, fb, rel)
    if suf == ".mcap":
        return archive_spread(fa, fb, rel)
    if suf in (".md", ".html", ".svg"):
        return text_spread(fa, fb, rel)
    if suf == ".png":
        return png_spread(fa, fb, rel)
    return []


def spread(runs: dict[str, Path]) -> pd.DataFrame:
    names = list(runs)
    base = runs[names[0]]
    rows: dict[tuple, dict] = {}
    for other in names[1:]:
        for fa in sorted(base.rglob("*")):
            rel = str(fa.relative_to(base))
            fb = runs[other] / rel
            if not fa.is_file() or not fb.exists() or fa.name.startswith("."):
                continue
            for r in file_spread(fa, fb, rel):
                key = (r["file"], r["section"], r["column"])
                r["paths"] = f"{names[0]} vs {other}"
                if key not in rows or (np.isfinite(r["max_rel"]) and r["max_rel"] > rows[key]["max_rel"]) \
                        or not np.isfinite(r["max_rel"]):
                    rows[key] = r
    return pd.DataFrame(list(rows.values()), columns=COLUMNS).sort_values(["file", "section", "column"])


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
    from pipeline.artifacts import write_bytes

    write_bytes(RESULTS / "spread.csv", table.to_csv(index=False).encode())
    with pd.option_context("display.width", 200, "display.max_rows", 10_000, "display.max_colwidth", 60):
        text = table.to_string(index=False)
    write_bytes(RESULTS / "spread.txt", (f"paths: {', '.join(names)}\n" + text + "\n").encode())
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
