"""Small, fast fixtures for the simulation, archive, metrics and figure tests.

A short copy of a paper case (same system and published gains, a few seconds
of horizon, an event off the 10 ms grid and simultaneous events) written to a
tmp folder, and an output folder holding the gains.csv / eigenvalues.csv the
stages read. Built from the published gains only, so the tests do not depend
on the synthesis stage.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "paper_cases"

#: (time s, area one-based, step pu): 1.005 s lies between grid points, and
#: 2.0 s steps two areas at once (like Case 2's 45 s event).
SHORT_EVENTS = ((0.5, 1, 0.1), (1.005, 2, 0.15), (2.0, 3, -0.12), (2.0, 1, 0.05))


def write_short_case(folder: Path, base: str = "case2", horizon: float = 4.0, dt: float = 0.01,
                     events=SHORT_EVENTS) -> Path:
    """A case file like ``base`` but with a short horizon and ``events``; returns its path."""
    import tomllib

    folder.mkdir(parents=True, exist_ok=True)
    src = CASES / f"{base}.toml"
    data = tomllib.loads(src.read_text())
    shutil.copy(CASES / data["system"], folder / data["system"])
    shutil.copy(CASES / data["published"], folder / data["published"])
    lines = [f'name = "short_{base}"', f'system = "{data["system"]}"', f'published = "{data["published"]}"',
             f'theorem = {data["theorem"]}', "", "[synthesis]"]
    lines += [f"{k} = {v!r}" for k, v in data["synthesis"].items()]
    if "regions" in data:
        lines += ["", "[regions]"]
        lines += [f"{k} = {{ a = {v['a']!r}, b = {v['b']!r} }}" for k, v in data["regions"].items()]
    lines += ["", "[simulation]", f"horizon = {horizon!r}", f"dt = {dt!r}"]
    for t, a, s in events:
        lines += ["", "[[disturbance]]", f"time = {t!r}", f"area = {a}", f"step = {s!r}"]
    path = folder / f"short_{base}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def stage_inputs(outdir: Path, case, extra_names=()) -> Path:
    """gains.csv (published, plus copies of it under ``extra_names``) and eigenvalues.csv in ``outdir``."""
    from pipeline.verify import audit
    from pipeline.infra.artifacts import write_csv
    from pipeline.model.design import Design, from_published, to_frame
    from pipeline.model.plant import build_plant

    plant = build_plant(case.system)
    pub = from_published(case.published, plant)
    designs = [pub] + [Design(n, pub.areas) for n in extra_names]
    write_csv(outdir / "gains.csv", pd.concat([to_frame(d) for d in designs], ignore_index=True))
    write_csv(outdir / "eigenvalues.csv", audit.eigen_frame(plant, case, designs))
    return outdir


def write_manifest(out: Path) -> Path:
    """A manifest that lists every file under ``out`` as written by one ``report`` stage: a complete
    run as far as ``pipeline reference`` checks (its source must be one, issue 21)."""
    from pipeline.infra.artifacts import sha256
    from pipeline.run.manifest import MANIFEST_VERSION, write_manifest

    outputs = {str(p.relative_to(out)): {"sha256": sha256(p), "size": p.stat().st_size}
               for p in sorted(out.rglob("*")) if p.is_file() and not p.name.startswith(".")
               and p.name != "manifest.json"}
    m = {"version": MANIFEST_VERSION, "stages": {"report": {"key": "k", "inputs": {}, "outputs": outputs}}}
    write_manifest(out / "manifest.json", m)
    return out / "manifest.json"
