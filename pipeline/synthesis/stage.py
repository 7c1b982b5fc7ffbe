"""Synthesis stage: the designs of one case, their checks and comparisons (files in, files out).

Designs written to synthesis_gains.csv (gains.csv format):
* ``integrated``: the case file's formulation at the case gamma. ``keeps_delta_a`` (both paper
  cases): certified on the true loop, Eq. (14) with Delta A in both equations (``pipeline.synthesis.sound``);
  a variant of the paper's LMIs: by the design rule (``pipeline.synthesis.integrated``, ``pipeline.lmi.rule``),
  certified on that variant's simplified loop (``variants.CERTIFIED_LOOPS``);
* ``separated``: Section 4's baseline by the rule (``pipeline.synthesis.separated``), each area's controller
  and observer alone, at the case gamma when every area problem is certified there, else at gamma_sep
  (its certificate's gamma_search); its certificate is per area (``per_area_disturbance``);
* ``integrated_at_separated_gamma``: only when gamma_sep != case gamma: the integrated design re-made
  at gamma_sep (from the integrated design's point), so the two strategies are also compared at
  equal gamma;
* ``separated_matched``: for a case whose integrated design is a variant of the paper's LMIs only,
  when ||K_i|| of integrated and separated differ by more than MATCH_RATIO: the baseline re-designed
  with its gain bounds capped at the integrated design's (matched effort). With keeps_delta_a the two
  designs' gain bounds are measured in different Lyapunov metrics, so a cap of one by the other
  compares nothing; equal effort is read off the trade-off fronts instead (``studies.fronts``).

Every design, the printed gains included, gets verification.csv's true-loop rows: its H-infinity
norm on Eq. (14) (``checks.verification``) and the smallest gamma the true-loop certificate proves
with its gains fixed (``true_loop_rows``). The formulation sweep is its own stage (``studies.sweep``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..verify import verification as checks
from . import findings
from ..verify import gaindiff
from . import integrated
from . import separated
from . import sound
from ..infra.artifacts import write_csv, write_json, write_text
from ..infra.provenance import provenance
from ..paper.cases import Case
from ..model.design import from_published, to_frame
from ..infra.errors import SynthesisError
from ..model.plant import build_plant
from ..lmi.scaling import Scaling
from ..lmi.variants import loop_class
from ..infra.loops import TRUE_LOOPS
from ..verify import regions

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


def true_loop_rows(plant, case: Case, designs, certs: dict) -> pd.DataFrame:
    """Per design, the smallest gamma the true-loop certificate (pipeline.synthesis.dissipative) proves with its
    gains fixed (``sound.true_loop_gamma``; inf when none), against the case gamma; written into each
    synthesised design's certificate too (``true_loop_analysis``), beside the loop its own certificate
    speaks about."""
    rows = []
    for d in designs:
        r = sound.true_loop_gamma(plant, case, d)
        g = r["gamma"] if r["gamma"] is not None else float("inf")
        rows.append(checks.row(d.name, "true_loop_certified_gamma", g, "value < limit", case.gamma))
        if d.name in certs:
            certs[d.name]["true_loop_analysis"] = dict(r, doc="pipeline.synthesis.sound.true_loop_gamma: the true-loop "
                                                       "certificate's analysis with the gains fixed")
    return pd.DataFrame(rows, columns=checks.VERIFICATION_COLUMNS)


DESIGNS_NAME = "synthesis_designs.csv"
DESIGNS_COLUMNS = ["design", "certified_loop", "certified", "gamma", "region_per_area", "region_eq13",
                   "region_true_loop", "certificate"]


def designs_frame(plant, case: Case, designs: list, certs: dict) -> pd.DataFrame:
    """synthesis_designs.csv, the companion of synthesis_gains.csv: per design (the printed gains first),
    which loop its certificate is of (``lmi.variants.loop_class``; the printed gains ``none``: audited,
    not certified), whether it is certified on the true loop, its certificate's gamma, and the smallest
    margin (1/s, positive inside) of each reading of Theorem 3's regions (``verify.regions``; empty for a
    reading that does not apply: without strips only the true loop's stability).

    Parameters
    ----------
    plant : Plant
        The case's plant.
    case : Case
        The case (its strips).
    designs : list of Design
        The designs, the printed gains included.
    certs : dict
        {design name: certificate record} (the printed gains have none).

    Returns
    -------
    pandas.DataFrame
        Columns ``DESIGNS_COLUMNS``.
    """
    rows = []
    for d in designs:
        c = certs.get(d.name)
        loop = loop_class(None if c is None else c.get("certified_loop"), c is not None and c.get("certified") is True)
        m = regions.readings(plant, case, d).groupby("reading")["margin"].min()
        gamma = (c.get("parameters") or {}).get("gamma") if c is not None else None
        rows.append({"design": d.name, "certified_loop": loop, "certified": loop in TRUE_LOOPS,
                     "gamma": float("nan") if gamma is None else float(gamma),
                     **{f"region_{r}": float(m.get(r, float("nan"))) for r in regions.READINGS},
                     "certificate": "" if c is None else f"certificate_{d.name}.json"})
    return pd.DataFrame(rows, columns=DESIGNS_COLUMNS)


def effort_ratio(a, b) -> float:
    """Largest over areas of max(||K_a,i|| / ||K_b,i||, its inverse)."""
    r = [np.linalg.norm(x["K"]) / np.linalg.norm(y["K"]) for x, y in zip(a.areas, b.areas)]
    return float(max(max(v, 1 / v) for v in r))


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: synthesise, verify and compare; write the synthesis artifacts of one case.

    Writes certificate_<design>.json for every design made or attempted, synthesis_gains.csv,
    synthesis_designs.csv (``designs_frame``), verification.csv, gain_comparison.csv (entrywise rows, and normwise rows with row = col = 0)
    and synthesis_findings.md. SynthesisError (one line, exit 2) when the case file's integrated
    design or the baseline cannot be certified.
    """
    outdir = Path(outdir)
    plant = build_plant(case.system)
    if case.published is None:
        raise SynthesisError(f"{case.path}: published: the synthesis comparison needs the published gains file")
    f = integrated.formulation(case)
    sound_design = f["design"] == sound.NAME
    if sound_design:
        d_int, c_int, start = sound.design(plant, case)
        if d_int is None:
            raise SynthesisError(f"{case.path}: synthesis: integrated design ({sound.NAME}, gamma = {case.gamma:g}) "
                                 f"not certified on the true loop: {c_int['reason']}")
    else:
        d_int, c_int = integrated.integrated(plant, case)
    d_sep, c_sep = separated.separated(plant, case)
    designs, certs = [d_int, d_sep], {"integrated": c_int, "separated": c_sep}
    g_sep = c_sep["parameters"]["gamma"]
    if g_sep != case.gamma:
        if sound_design:
            d, c, _ = sound.design(plant, case, gamma=g_sep, name="integrated_at_separated_gamma", start_point=start)
            if d is None:
                raise SynthesisError(f"{case.path}: synthesis: integrated_at_separated_gamma not certified: {c['reason']}")
        else:
            sc = c_int["scaling"]
            d, c = integrated.integrated(plant, case, gamma=g_sep, name="integrated_at_separated_gamma",
                                         hints=(Scaling(tuple(sc["z"]), tuple(sc["q"])),))
        designs.append(d)
        certs[d.name] = c
    if not sound_design:
        ratio = effort_ratio(d_sep, d_int)
        if ratio > MATCH_RATIO:
            d, c = separated.matched(plant, case, c_int, gamma=g_sep, own=c_sep)
            c["effort_ratio_before"] = ratio
            certs["separated_matched"] = c
            if d is not None:
                designs.append(d)
    pub = from_published(case.published, plant)
    ver = pd.concat([checks.verification(plant, case, [pub] + designs), gamma_rows(case, c_sep),
                     true_loop_rows(plant, case, [pub] + designs, certs)], ignore_index=True)
    comp = pd.concat([gaindiff.gain_comparison(pub, designs), gaindiff.normwise(pub, designs)], ignore_index=True)
    prov = provenance()
    written = []
    for name, c in certs.items():
        c["provenance"] = prov
        written.append(write_json(outdir / f"certificate_{name}.json", _jsonable(c)))
    written += [write_csv(outdir / "synthesis_gains.csv", pd.concat([to_frame(d) for d in designs], ignore_index=True)),
                write_csv(outdir / DESIGNS_NAME, designs_frame(plant, case, [pub] + designs, certs)),
                write_csv(outdir / "verification.csv", ver),
                write_csv(outdir / "gain_comparison.csv", comp),
                write_text(outdir / "synthesis_findings.md", findings.synthesis_text(case, certs, ver, comp, designs))]
    return written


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
