"""Regenerated artifacts against the committed reference set, by decoded value.

Tables are compared column by column: key columns (text, integers, booleans)
exactly, float columns within ``atol + rtol * |reference|`` from the one
reviewed tolerance file ``artifacts/reference/tolerances.toml``. Archives are
compared through a digest decoded from the MCAP itself (per topic: sample
count; per signal: min, max and the values at fixed times), so a truncated or
re-encoded file is judged by what it contains, never by its bytes.
"""
from __future__ import annotations

import json
import math
import shutil
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .artifacts import write_json

ARCHIVE = "timeseries.mcap"
DIGEST = "timeseries_digest.json"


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


# --------------------------------------------------------------------------- archive digest

def digest_archive(path: Path, times: list[float]) -> dict:
    """Per topic: sample count; per numeric signal: min, max, value at ``times`` (s).

    Reads the whole file through the package's reader, so a truncated or
    corrupt archive raises instead of producing a digest.
    """
    from .archive import list_topics, read_topic

    out = {}
    for topic in list_topics(path):
        df = read_topic(path, topic)
        t = df["t"].to_numpy()
        sig = {}
        for col in df.columns:
            if col == "t" or not np.issubdtype(df[col].dtype, np.number):
                continue
            v = df[col].to_numpy(dtype=float)
            idx = [int(np.argmin(np.abs(t - s))) for s in times]
            sig[col] = {"min": float(v.min()), "max": float(v.max()),
                        "at": {f"{times[k]:g}": float(v[i]) for k, i in enumerate(idx)}}
        out[topic] = {"count": int(len(df)), "signals": sig}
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


def compare_digest(fresh: dict, ref: dict, name: str, tol: dict) -> list[Mismatch]:
    out = []
    atol, rtol = tol.get("atol", 0.0), tol.get("rtol", 0.0)
    for topic, rd in ref.items():
        if topic not in fresh:
            out.append(Mismatch(name, topic, "topic", "missing", "present", "present"))
            continue
        fd = fresh[topic]
        if fd["count"] != rd["count"]:
            out.append(Mismatch(name, topic, "sample count", str(fd["count"]), str(rd["count"]), "equal"))
        for sig, rs in rd["signals"].items():
            fs = fd["signals"].get(sig)
            if fs is None:
                out.append(Mismatch(name, topic, sig, "missing", "present", "present"))
                continue
            pairs = [("min", fs["min"], rs["min"]), ("max", fs["max"], rs["max"])]
            pairs += [(f"at {t} s", fs["at"].get(t, math.nan), v) for t, v in rs["at"].items()]
            for q, fv, rv in pairs:
                lim = atol + rtol * abs(rv)
                if not abs(fv - rv) <= lim:
                    out.append(Mismatch(name, topic, f"{sig} {q}", f"{fv:.10g}", f"{rv:.10g}", f"{lim:.3g}"))
    for topic in fresh.keys() - ref.keys():
        out.append(Mismatch(name, topic, "topic", "present", "missing", "absent"))
    return out


def compare_dirs(fresh: Path, reference: Path) -> list[Mismatch]:
    """Every reference table and archive digest against the fresh artifacts."""
    tol = load_tolerances(reference / "tolerances.toml")
    out = []
    for rpath in sorted(reference.rglob("*.csv")):
        rel = rpath.relative_to(reference)
        fpath = fresh / rel
        if not fpath.exists():
            out.append(Mismatch(str(rel), "file", "file", "missing", "present", "present"))
            continue
        out += compare_table(pd.read_csv(fpath), pd.read_csv(rpath), str(rel), tol.get(rpath.stem, {}))
    times = tol["archive"]["times"]
    for rpath in sorted(reference.rglob(DIGEST)):
        rel = rpath.relative_to(reference)
        apath = fresh / rel.parent / ARCHIVE
        if not apath.exists():
            out.append(Mismatch(str(rel.parent / ARCHIVE), "file", "file", "missing", "present", "present"))
            continue
        try:
            fd = digest_archive(apath, times)
        except Exception as err:  # a truncated or corrupt archive is a mismatch, not a crash
            out.append(Mismatch(str(rel.parent / ARCHIVE), "file", "readable", f"{type(err).__name__}: {err}",
                                "readable", "readable"))
            continue
        out += compare_digest(fd, json.loads(rpath.read_text()), str(rel.parent / ARCHIVE), tol["archive"])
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
    return "\n".join(lines + [f"{len(rows)} quantities out of tolerance"])


#: Tables copied into the reference set, per case.
REFERENCE_TABLES = ("gains.csv", "consistency.csv", "eigenvalues.csv", "verification.csv",
                    "gain_comparison.csv", "formulations.csv", "metrics.csv")


def write_reference(artifacts: Path, reference: Path, cases: list[str]) -> list[Path]:
    """Refresh the reference set from a run's artifacts (reviewed like code)."""
    tol = load_tolerances(reference / "tolerances.toml")
    written = []
    for case in cases:
        for name in REFERENCE_TABLES:
            src = artifacts / case / name
            if src.exists():
                dst = reference / case / name
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                written.append(dst)
        arch = artifacts / case / ARCHIVE
        if arch.exists():
            written.append(write_json(reference / case / DIGEST, digest_archive(arch, tol["archive"]["times"])))
    for name in ("claims.csv",):
        if (artifacts / name).exists():
            shutil.copyfile(artifacts / name, reference / name)
            written.append(reference / name)
    if (artifacts / "manifest.json").exists():
        shutil.copyfile(artifacts / "manifest.json", reference / "manifest.json")
        written.append(reference / "manifest.json")
    return written
