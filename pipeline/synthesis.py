"""Synthesis stage: the designs of one case, their checks and comparisons (files in, files out).

Designs written to synthesis_gains.csv (gains.csv format):
* ``integrated``: the case file's formulation by the design rule (``pipeline.integrated``,
  ``pipeline.rule``) at the case gamma;
* ``separated``: Section 4's baseline by the same rule (``pipeline.separated``), at the case gamma
  when every area problem is certified there, else at gamma_sep (its certificate's gamma_search);
* ``integrated_at_separated_gamma``: only when gamma_sep != case gamma: the integrated design
  re-made at gamma_sep, so the two strategies can also be compared at equal gamma;
* ``separated_matched``: only when ||K_i|| of integrated and separated differ by more than
  MATCH_RATIO in some area: the baseline re-designed with its controller gain bounds capped at the
  integrated design's rho_K,i (matched effort); its record is in certificate_separated_matched.json
  (certified false, with the reason, when no such design exists);
* ``integrated_coupled``: only for a ``decoupled`` case file: the interactions kept
  (``integrated.coupled_at_smallest_gamma``); record in certificate_integrated_coupled.json.

The formulation sweep is its own stage (``run_sweep`` -> ``studies.formulations.run``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from . import checks, findings, gaindiff, integrated, separated
from .artifacts import provenance, write_csv, write_json, write_text
from .cases import Case
from .design import from_published, to_frame
from .errors import SynthesisError
from .integrated import case_spec, formulation  # noqa: F401  (re-exported: callers of the old synthesis API)
from .model import build_plant
from .scaling import Scaling

#: Effort ratio (||K_i|| of one design over the other's, either way) above which a matched-effort
#: baseline is added (issue 8 item 5).
MATCH_RATIO = 2.0


def gamma_rows(case: Case, cert_sep: dict) -> pd.DataFrame:
    """Verification rows of the separated baseline's gamma against the case gamma."""
    g = cert_sep.get("gamma_search")
    rows = []
    if g is not None:
        rows.append(checks.row("separated", "gamma_sep", g["gamma_sep"], "value <= limit", case.gamma))
    return pd.DataFrame(rows, columns=checks.VERIFICATION_COLUMNS)


def effort_ratio(a, b) -> float:
    """Largest over areas of max(||K_a,i|| / ||K_b,i||, its inverse)."""
    r = [np.linalg.norm(x["K"]) / np.linalg.norm(y["K"]) for x, y in zip(a.areas, b.areas)]
    return float(max(max(v, 1 / v) for v in r))


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: synthesise, verify and compare; write the synthesis artifacts of one case.

    Writes certificate_<design>.json for every design made or attempted, synthesis_gains.csv,
    verification.csv, gain_comparison.csv (entrywise rows, and normwise rows with row = col = 0)
    and synthesis_findings.md. SynthesisError (one line, exit 2) when the case file's integrated
    design or the baseline cannot be certified.
    """
    outdir = Path(outdir)
    plant = build_plant(case.system)
    if case.published is None:
        raise SynthesisError(f"{case.path}: published: the synthesis comparison needs the published gains file")
    d_int, c_int = integrated.integrated(plant, case)
    d_sep, c_sep = separated.separated(plant, case)
    designs, certs = [d_int, d_sep], {"integrated": c_int, "separated": c_sep}
    g_sep = c_sep["parameters"]["gamma"]
    if g_sep != case.gamma:
        sc = c_int["scaling"]
        d, c = integrated.integrated(plant, case, gamma=g_sep, name="integrated_at_separated_gamma",
                                     hints=(Scaling(tuple(sc["z"]), tuple(sc["q"])),))
        designs.append(d)
        certs[d.name] = c
    ratio = effort_ratio(d_sep, d_int)
    if ratio > MATCH_RATIO:
        d, c = separated.matched(plant, case, c_int, gamma=g_sep, own=c_sep)
        c["effort_ratio_before"] = ratio
        certs["separated_matched"] = c
        if d is not None:
            designs.append(d)
    if integrated.formulation(case)["variant"] == "decoupled":
        d, c = integrated.coupled_at_smallest_gamma(plant, case)
        certs["integrated_coupled"] = c
        if d is not None:
            designs.append(d)
    pub = from_published(case.published, plant)
    ver = pd.concat([checks.verification(plant, case, [pub] + designs), gamma_rows(case, c_sep)], ignore_index=True)
    comp = pd.concat([gaindiff.gain_comparison(pub, designs), gaindiff.normwise(pub, designs)], ignore_index=True)
    prov = provenance()
    written = []
    for name, c in certs.items():
        c["provenance"] = prov
        written.append(write_json(outdir / f"certificate_{name}.json", _jsonable(c)))
    written += [write_csv(outdir / "synthesis_gains.csv", pd.concat([to_frame(d) for d in designs], ignore_index=True)),
                write_csv(outdir / "verification.csv", ver),
                write_csv(outdir / "gain_comparison.csv", comp),
                write_text(outdir / "synthesis_findings.md", findings.synthesis_text(case, certs, ver, comp, designs))]
    return written


def run_sweep(case: Case, outdir: Path, workers: int | None = None) -> list[Path]:
    """Stage: the formulation sweep (``studies.formulations.run``: formulations.csv,
    formulations_findings.md) and the feasible-set study (``studies.feasible_set.run``:
    feasible_set.csv, feasible_set_findings.md). Two studies in one stage so that stages.py need
    not change; each is a stage function of its own and can become its own stage. ``workers`` is
    accepted for old callers (bench) and ignored: parallelism is ``studies.runner``'s."""
    from .studies import feasible_set, formulations
    return formulations.run(case, outdir) + feasible_set.run(case, outdir)


def _jsonable(obj):
    """numpy and non-finite floats -> JSON (NaN/inf as strings, so the file stays strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else str(v)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj
