"""``manifest.json``: what each stage of a run read and wrote, by sha256.

A stage whose key and outputs match its record is skipped (``record_is_fresh``); a manifest that
does not parse or has the wrong shape is moved aside, never deleted (``load_manifest``); a record
whose file changed on disk is dropped so its stage reruns (``verify_artifacts``). Written
atomically after every stage (``write_manifest``), so a killed run leaves a manifest that
describes exactly the files on disk.
"""
from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

from ..infra.artifacts import sha256, write_json

MANIFEST_VERSION = 1


_HEX64 = re.compile(r"[0-9a-f]{64}")


def manifest_problem(m) -> str | None:
    """Why ``m`` is not a manifest this version can trust, or None."""
    if not isinstance(m, dict):
        return f"top level is {type(m).__name__}, not an object"
    if m.get("version") != MANIFEST_VERSION:
        return f"version {m.get('version')!r}, expected {MANIFEST_VERSION}"
    stages = m.get("stages")
    if not isinstance(stages, dict):
        return "no 'stages' object"
    for name, rec in stages.items():
        if not isinstance(rec, dict) or not isinstance(rec.get("key"), str) \
                or not isinstance(rec.get("outputs"), dict) or not isinstance(rec.get("inputs", {}), dict):
            return f"stage {name!r}: record needs key, inputs, outputs"
        for rel, meta in rec["outputs"].items():
            if not isinstance(rel, str) or Path(rel).is_absolute() or ".." in Path(rel).parts:
                return f"stage {name!r}: output path {rel!r} is not inside the output folder"
            if not isinstance(meta, dict) or not isinstance(meta.get("sha256"), str) \
                    or not _HEX64.fullmatch(meta["sha256"]) or type(meta.get("size")) is not int:
                return f"stage {name!r}: output {rel!r} needs sha256 and size"
    if not isinstance(m.get("artifacts", {}), dict):
        return "'artifacts' is not an object"
    for rel, meta in m.get("artifacts", {}).items():
        if not isinstance(meta, dict) or not isinstance(meta.get("sha256"), str) \
                or not isinstance(meta.get("stage"), str):
            return f"artifact {rel!r} needs sha256 and stage"
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            return f"artifact path {rel!r} is not inside the output folder"
    return None


def load_manifest(path: Path, log=print) -> dict:
    """The manifest at ``path``, or a new one; a corrupt one is moved aside (never deleted)."""
    empty = {"version": MANIFEST_VERSION, "stages": {}}
    if not path.exists():
        return empty
    try:
        m = json.loads(path.read_bytes().decode("utf-8"))
        problem = manifest_problem(m)
    except (ValueError, RecursionError) as err:        # JSON and UTF-8 errors are ValueErrors
        problem = f"does not parse ({type(err).__name__}: {str(err)[:80]})"
    if problem is None:
        return m
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    aside = path.with_name(f"{path.name}.corrupt-{stamp}")
    os.replace(path, aside)
    log(f"manifest.json: {problem}; moved aside to {aside.name}, every stage reruns")
    return empty


def verify_artifacts(manifest: dict, out: Path, log=print, hasher=sha256) -> list[str]:
    """Drop the record of every stage whose manifest artifact is missing or changed on disk.

    Checks both the per-artifact table and each stage's own output list, so
    a manifest edited in one place and not the other is caught too.
    """
    bad: dict[str, str] = {}
    claimed = [(rel, meta.get("stage"), meta) for rel, meta in manifest.get("artifacts", {}).items()]
    claimed += [(rel, name, meta) for name, rec in manifest["stages"].items() for rel, meta in rec["outputs"].items()]
    for rel, stage, meta in claimed:
        if stage in bad or stage not in manifest["stages"]:
            continue
        p = out / rel
        if not p.is_file():
            bad[stage] = f"{rel} is missing"
        elif p.stat().st_size != meta.get("size", p.stat().st_size) or hasher(p) != meta["sha256"]:
            bad[stage] = f"{rel} differs from its sha256 in the manifest"
    for stage, why in bad.items():
        del manifest["stages"][stage]
        log(f"{stage:<22} stale    ({why}): reruns")
    return sorted(bad)


def record_is_fresh(record: dict | None, key: str, out: Path, hasher=sha256) -> bool:
    """The stage's record has this key and every output it lists is on disk with its size and sha256."""
    if not record or record.get("key") != key:
        return False
    for rel, meta in record["outputs"].items():
        p = out / rel
        if not p.is_file() or p.stat().st_size != meta["size"] or hasher(p) != meta["sha256"]:
            return False
    return True


def write_manifest(path: Path, manifest: dict) -> None:
    """The manifest with its per-artifact table rebuilt from the stage records, written atomically."""
    artifacts = {}
    for name, rec in manifest["stages"].items():
        for rel, meta in rec["outputs"].items():
            artifacts[rel] = {**meta, "stage": name, "stage_inputs": rec["inputs"]}
    manifest["artifacts"] = dict(sorted(artifacts.items()))
    write_json(path, manifest)
