"""The design half of the trade-off fronts (``pipeline.studies.fronts``): every design of the fronts,
as the stage ``<case>/fronts_designs``.

The families and why: ``fronts``' docstring. Own module and own stage, so that an edit of a load step
(which the response half reads) re-runs the simulations only, not the fronts' syntheses (stage keys
hash their modules' source and the case-file fields they read: this half reads no load step).

Stage ``<case>/fronts_designs`` (``run_designs``; fields ``stages.DESIGN_FIELDS``; needs
synthesis_gains.csv and the two rule designs' certificates). Writes
  - ``fronts_designs.csv``, one row per design (``DESIGNS_COLUMNS``): method (integrated, separated,
    published), family (rule, gamma_cap, seeded, decay), point (1-based within the family; 0 for the
    rule designs and the printed gains), knob (cap factor c, seed's cap factor, or decay rate alpha,
    1/s; empty for point 0), designed (bool: the method's own certificate passed, or the printed gains),
    certified_loop (``lmi.variants.loop_class``: true_loop_strips / true_loop for an integrated design,
    per_area for a separated one, none for the printed gains), certified (bool: certified_loop is a true
    loop), loop_margin (1/s: the true-loop region reading of ``verify.regions`` against the case's strips,
    positive inside; every design alike), gamma (the design's certified gamma, empty when none), reason
    (why not designed, empty otherwise), design (the name of its rows in fronts_gains.csv);
  - ``fronts_gains.csv``, the designed rows' gains in the gains.csv layout (``design.to_frame``, values
    repr-exact, so the response half simulates bit-identical gains).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.cases import Case
from ..model.design import Design, from_K_L1, from_frame, to_frame
from ..infra.errors import InputError, SynthesisError
from ..model.plant import build_plant
from ..infra.parallel import map_tasks
from ..infra.loops import TRUE_LOOPS
from ..lmi.variants import CERTIFIED_LOOPS, loop_class
from ..verify import regions

#: The separated baseline's certificate is of each area alone (``lmi.variants.CERTIFIED_LOOPS``).
SEPARATED_LOOP = CERTIFIED_LOOPS["separated"][0]

CAP_FACTORS = tuple(float(10 ** (3 * k / 9)) for k in range(10))
#: Decay rates of the equal-decay family (1/s): every controller and observer eigenvalue left of -alpha.
DECAY_RATES = (0.1, 0.3, 1.0)
#: Left edge of the decay strips (1/s): far enough left that no design's eigenvalue reaches it.
DECAY_LEFT = -100.0
METHODS = ("integrated", "separated")
FAMILIES = ("gamma_cap", "seeded", "decay")
FRONT_STEPS = 3
#: Separated front points the seeded family starts from (1-based): every other cap and the last, the
#: span of the separated front at half the cost (measured: 2.4 s of CPU a seeded point, Case 1).
SEEDED_POINTS = (1, 3, 5, 7, 10)


def _rho_refs(outdir: Path) -> dict:
    """Each method's rule design: its per-area gain bounds rho_K,i and what a front point starts from."""
    ci = json.loads((outdir / "certificate_integrated.json").read_text(encoding="utf-8"))
    cs = json.loads((outdir / "certificate_separated.json").read_text(encoding="utf-8"))
    return {"integrated": {"rho": [float(v) for v in ci["rho_K"]], "point": ci["point"]},
            "separated": {"rho": [float(v) for v in cs["rule"]["rho_K"]],
                          "weight": [float(a["controller"]["weight"]) for a in cs["areas"]]}}


def decay_case(case: Case, alpha: float) -> Case:
    """The case with strips asking every controller and observer eigenvalue left of -alpha (kept where
    the case's own strips ask more)."""
    import dataclasses

    from ..paper.cases import Strip

    ctrl = case.control_strip
    obs = case.observer_strip
    c = Strip(min(ctrl.a, DECAY_LEFT) if ctrl else DECAY_LEFT, min(ctrl.b, -alpha) if ctrl else -alpha)
    o = Strip(min(obs.a, DECAY_LEFT) if obs else DECAY_LEFT, min(obs.b, -alpha) if obs else -alpha)
    return dataclasses.replace(case, control_strip=c, observer_strip=o)


def decay_task(task: tuple) -> dict:
    """One point of the equal-decay family: each method's design of smallest gamma with the strips of
    ``decay_case`` (the integrated design's control strip on A - BK + Delta A, the separated baseline's
    per area: what each method can impose); no cap. Smallest gamma, not the rule at the case gamma:
    measured, with Re < -0.1 on A - BK + Delta A no start of the integrated method is certified at
    Case 1's gamma = 7.5 within 10 feasibility steps, and the separated baseline has no design at 7.5."""
    case, method, k, alpha = task
    plant = build_plant(case.system)
    dc = decay_case(case, alpha)
    name = f"{method}_decay_{k + 1}"
    try:
        if method == "integrated":
            from ..synthesis import sound

            d, cert, _ = sound.design(plant, dc, gamma=None, name=name, objective="min_gamma", steps=FRONT_STEPS,
                                      map_fn=map)
            return {"method": method, "family": "decay", "point": k + 1, "knob": alpha, "design": _gains(d),
                    "gamma": cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"],
                    "loop": cert["certified_loop"]}
        return _separated_min_gamma(plant, dc, method, "decay", k, alpha, None)
    except SynthesisError as err:
        return {"method": method, "family": "decay", "point": k + 1, "knob": alpha, "design": None,
                "gamma": None, "reason": str(err)}


def _separated_min_gamma(plant, case: Case, method: str, family: str, k: int, knob: float, ref) -> dict:
    """The separated method's min-gamma design: every area's controller (capped when ``ref``) and observer
    at its smallest gamma (``separated.min_gamma_area``), the design's gamma the largest."""
    from ..synthesis import separated
    from ..synthesis.integrated import case_spec

    spec = case_spec(plant, case)
    K, L1, gam, why = [], [], [], []
    for i in range(plant.n_areas):
        cap = None if ref is None else knob * ref["rho"][i]
        w = 1.0 if ref is None else ref["weight"][i]
        rc = separated.min_gamma_area(spec, i, "controller", cap=cap, w=w)
        ro = separated.min_gamma_area(spec, i, "observer")
        for r in (rc, ro):
            gam.append(r["gamma"])
            if not r["certified"]:
                why.append(r["reason"])
        K.append(rc["gain"])
        L1.append(ro["gain"])
    ok = not why and all(g is not None for g in gam)
    d = from_K_L1(f"{method}_{family}_{k + 1}", K, L1, plant) if ok else None
    return {"method": method, "family": family, "point": k + 1, "knob": knob, "design": _gains(d),
            "gamma": max(gam) if ok else None, "reason": "; ".join(why), "loop": SEPARATED_LOOP}


def seeded_task(task: tuple) -> dict:
    """The integrated method at the separated front's effort: from separated front point k (its gains,
    certified on the true loop by the analysis, ``ica.initial_point``), min gamma with every area's gain
    bound capped at the seed's own (in the true-loop certificate's metric): the integrated method's
    answer at no more effort than the baseline's design, the direction that is feasible (the reverse,
    a separated design capped at the integrated one's bound, is not: the rule gives the separated
    method's smallest bound, which the integrated designs' lie far below)."""
    case, k, knob, gains = task
    plant = build_plant(case.system)
    from ..synthesis import ica
    from ..synthesis import sound

    if gains is None:
        return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": None,
                "gamma": None, "reason": "the seed is not certified"}
    pb = sound.problem(plant, case, None)
    K = [np.array(a) for a, _ in gains]
    L1 = [np.array(m) for _, m in gains]
    for kappa in ica.KAPPA_LADDER:
        pb.kappa = kappa
        pt, an = ica.initial_point(pb, K, L1)
        if an["gamma"] is not None:
            break
    else:
        return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": None,
                "gamma": None, "reason": "the seed has no true-loop certificate at any gamma"}
    caps = tuple(ica.gain_bound(pt.K[i], pt.P[i]) * (1 + 1e-6) for i in range(plant.n_areas))
    d, cert, _ = sound.design(plant, case, gamma=None, name=f"integrated_seeded_{k + 1}", caps=caps,
                              objective="min_gamma", steps=FRONT_STEPS, start_point=(pt, pb.kappa), map_fn=map)
    return {"method": "integrated", "family": "seeded", "point": k + 1, "knob": knob, "design": _gains(d),
            "gamma": cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"],
            "loop": cert["certified_loop"]}


def front_task(task: tuple) -> dict:
    """One point of the min-gamma family under caps: {"method", "family", "point", "knob", "design" (gains)
    or None, "gamma", "reason"}."""
    case, method, k, c, ref = task
    plant = build_plant(case.system)
    name = f"{method}_front_{k + 1}"
    if method == "integrated":
        from ..synthesis import sound

        caps = tuple(c * r for r in ref["rho"])
        d, cert, _ = sound.design(plant, case, gamma=None, name=name, caps=caps, objective="min_gamma",
                                  steps=FRONT_STEPS, start_point=sound.point_from_record(ref["point"]),
                                  map_fn=map)
        return {"method": method, "family": "gamma_cap", "point": k + 1, "knob": c, "design": _gains(d), "gamma":
                cert["parameters"]["gamma"] if d is not None else None, "reason": cert["reason"],
                "loop": cert["certified_loop"]}
    return _separated_min_gamma(plant, case, method, "gamma_cap", k, c, ref)


def _gains(d: Design | None):
    return None if d is None else [(a["K"].tolist(), a["L1"].tolist()) for a in d.areas]


def _marked(case: Case, outdir: Path) -> list[dict]:
    """Point 0 of each method, its rule design (synthesis_gains.csv), and of ``published``, the printed
    gains: the designs the report compared before the fronts, marked on them."""
    from ..model.design import from_frame, from_published

    plant = build_plant(case.system)
    gains = pd.read_csv(Path(outdir) / "synthesis_gains.csv")
    certs = {m: json.loads((Path(outdir) / f"certificate_{m}.json").read_text(encoding="utf-8")) for m in METHODS}
    out = []
    for m in METHODS:
        d = from_frame(gains, m)
        out.append({"method": m, "family": "rule", "point": 0, "knob": float("nan"), "design": _gains(d),
                    "gamma": certs[m]["parameters"]["gamma"], "reason": "the rule design",
                    "loop": certs[m].get("certified_loop") if certs[m].get("certified") is True else None})
    if case.published is not None:
        d = from_published(case.published, plant)
        out.append({"method": "published", "family": "rule", "point": 0, "knob": float("nan"), "design": _gains(d),
                    "gamma": float("nan"), "reason": "the printed gains", "loop": None})
    return out


DESIGNS_NAME = "fronts_designs.csv"
GAINS_NAME = "fronts_gains.csv"
DESIGNS_COLUMNS = ["method", "family", "point", "knob", "designed", "certified_loop", "certified", "loop_margin",
                   "gamma", "reason", "design"]


def records(case: Case, outdir: Path) -> list[dict]:
    """Every design of the fronts: point 0 (``_marked``), the cap families, the seeded and decay families."""
    ref = _rho_refs(Path(outdir))
    tasks = [(case, m, k, c, ref[m]) for m in METHODS for k, c in enumerate(CAP_FACTORS)]
    recs = _marked(case, outdir) + map_tasks(front_task, tasks, desc=f"{case.name}: fronts")
    seeds = [r for r in recs if r["method"] == "separated" and r["family"] == "gamma_cap"
             and r["point"] in SEEDED_POINTS]
    recs += map_tasks(seeded_task, [(case, r["point"] - 1, r["knob"], r["design"]) for r in seeds],
                      desc=f"{case.name}: integrated at the separated front's effort")
    recs += map_tasks(decay_task, [(case, m, k, a) for m in METHODS for k, a in enumerate(DECAY_RATES)],
                      desc=f"{case.name}: equal decay")
    return recs


def _name(r: dict) -> str:
    return f"{r['method']}_{r['family']}_{r['point']}"


def tables(case: Case, recs: list[dict]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(fronts_designs.csv, fronts_gains.csv) of the records."""
    plant = build_plant(case.system)
    rows, frames = [], []
    for r in recs:
        ok = r["design"] is not None
        loop = loop_class(r.get("loop"), ok)
        margin = float("nan")
        if ok:
            d = from_K_L1(_name(r), [np.array(k) for k, _ in r["design"]], [np.array(m) for _, m in r["design"]], plant)
            frames.append(to_frame(d))
            rd = regions.readings(plant, case, d)
            margin = float(rd.loc[rd["reading"] == "true_loop", "margin"].min())
        rows.append({"method": r["method"], "family": r["family"], "point": r["point"], "knob": r["knob"],
                     "designed": ok, "certified_loop": loop, "certified": loop in TRUE_LOOPS, "loop_margin": margin,
                     "gamma": r["gamma"] if r["gamma"] is not None else float("nan"),
                     "reason": "" if ok else r["reason"], "design": _name(r)})
    gains = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["design"])
    return pd.DataFrame(rows, columns=DESIGNS_COLUMNS), gains


def read_designs(outdir: Path) -> list[dict]:
    """The design stage's two files back as records ({"method", ..., "design": gains or None})."""
    outdir = Path(outdir)
    dpath, gpath = outdir / DESIGNS_NAME, outdir / GAINS_NAME
    designs = pd.read_csv(dpath, keep_default_na=False, na_values=[""])
    missing = [c for c in DESIGNS_COLUMNS if c not in designs.columns]
    if missing:
        raise InputError(dpath, "columns", f"missing {', '.join(missing)} (written by the fronts_designs stage)")
    flags = {True: True, False: False, "True": True, "False": False}
    bad = [v for v in designs["designed"] if v not in flags]
    if bad:
        raise InputError(dpath, "designed", f"not a boolean: {bad[0]!r}")
    gains = pd.read_csv(gpath)
    out = []
    for r in designs.to_dict("records"):
        ok = flags[r["designed"]]
        g = None
        if ok:
            try:
                d = from_frame(gains, r["design"])
            except KeyError:
                raise InputError(gpath, "design", f"no gains for design {r['design']!r} of {dpath.name}") from None
            g = [(a["K"].tolist(), a["L1"].tolist()) for a in d.areas]
        gam = r["gamma"]
        out.append({"method": r["method"], "family": r["family"], "point": int(r["point"]),
                    "knob": float(r["knob"]) if r["knob"] == r["knob"] else float("nan"), "design": g,
                    "gamma": None if gam != gam else float(gam), "reason": r["reason"] if isinstance(r["reason"], str) else "",
                    "certified": r["certified_loop"] in TRUE_LOOPS})
    return out


def run_designs(case: Case, outdir: Path) -> list[Path]:
    """Stage ``<case>/fronts_designs``: the rule designs' certificates -> fronts_designs.csv, fronts_gains.csv."""
    from ..infra.artifacts import write_csv

    outdir = Path(outdir)
    designs, gains = tables(case, records(case, outdir))
    return [write_csv(outdir / DESIGNS_NAME, designs), write_csv(outdir / GAINS_NAME, gains)]
