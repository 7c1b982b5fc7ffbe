"""Synthetic artifact tables for the claims tests: every table a check reads, small enough to reason about.

Two cases with deliberately non-paper names: ``alpha`` (Theorem 2, no strips)
and ``beta`` (Theorem 3, strips), designs ``published``, ``integrated`` and
``separated``. Every number is chosen so that each check's verdict is known
by hand; the tests then move one number and watch the verdict move.
"""
from __future__ import annotations

import pandas as pd

DESIGNS = ("published", "integrated", "separated")
CONTROL, OBSERVER = (-30.0, -1.0), (-40.0, -2.0)


def eig_rows(design, rows, strip=True):
    """rows: (scope, system, real, imag, mode); inside is computed from the strips."""
    out = []
    for scope, system, re, im, mode in rows:
        s = {"controller": CONTROL, "observer": OBSERVER, "closed_loop": (-40.0, -1.0)}[system] if strip else None
        out.append(dict(design=design, scope=scope, system=system, real=re, imag=im,
                        strip_low=s[0] if s else "", strip_high=s[1] if s else "",
                        inside=str(s[0] < re < s[1]) if s else "", mode=mode))
    return out


def eigenvalues(strip: bool, slow: dict[str, float] | None = None, imag: dict[str, float] | None = None):
    """One eigenvalue per (scope, system) plus the conserved mode; ``slow[d]`` is d's global controller mode."""
    slow = slow or {"published": -1.5, "integrated": -1.5, "separated": -2.0}
    imag = imag or {"published": 0.1, "integrated": 0.1, "separated": 1.0}
    rows = []
    for d in DESIGNS:
        rows += eig_rows(d, [("area1", "controller", -3.0, imag[d], ""), ("area1", "observer", -5.0, 0.0, ""),
                             ("global", "controller", 0.0, 0.0, "conserved_tie_sum"),
                             ("global", "controller", slow[d], imag[d], ""),
                             ("global", "observer", -5.0, 0.0, ""),
                             ("composite", "closed_loop", 0.0, 0.0, "conserved_tie_sum"),
                             ("composite", "closed_loop", slow[d], imag[d], "")], strip)
    return pd.DataFrame(rows)


def metrics(n_steps=2, steps=(0.1, 0.15), scale=None, effort=None):
    """Long metrics.csv: df/dPtie/ACE per design with peak and settling ``scale[d]`` times a base; u effort."""
    scale = scale or {"published": 0.5, "integrated": 0.5, "separated": 1.0}
    effort = effort or {"published": 1.0, "integrated": 1.0, "separated": 1.5}
    rows = []
    for d in DESIGNS:
        for area in (1, 2, 3):
            for step in range(1, n_steps + 1):
                k = dict(design=d, area=area, step=step, step_time=5.0 * step, window_end=5.0 * step + 5)
                for sig in ("df", "dPtie", "ACE"):
                    for m, v in (("peak", 1e-3 * scale[d]), ("settling_time", 10.0 * scale[d]),
                                 ("zero_crossings", 2.0 * scale[d]), ("itae", 1.0 * scale[d])):
                        rows.append({**k, "signal": sig, "metric": m, "value": v, "unit": ""})
                for m, v in (("peak", 0.1 * effort[d]), ("peak_rate", 1.0 * effort[d]), ("integral_u2", 0.5)):
                    rows.append({**k, "signal": "u", "metric": m, "value": v, "unit": ""})
                inc = steps[step - 1] if area == step else 0.0
                rows.append({**k, "signal": "d", "metric": "increment", "value": inc, "unit": "pu"})
    return pd.DataFrame(rows)


def verification(gamma: float, norms: dict[str, float]):
    rows = []
    for d in DESIGNS:
        rows.append(dict(design=d, check="hinf_identity", value=norms[d], limit=gamma, passed=norms[d] < gamma))
        rows.append(dict(design=d, check="hinf_frequency_frequency", value=norms[d] / 10, limit=gamma,
                         passed=norms[d] / 10 < gamma))
    return pd.DataFrame(rows)


def gain_comparison(rel: float):
    rows = []
    for area in (1, 2, 3):
        for col, pub in enumerate((100.0, 5.0, 3.0, 20.0, 6.0), start=1):
            rows.append(dict(design="integrated", area=area, matrix="K", row=1, col=col, published=pub,
                             reproduced=pub * (1 + rel), abs_diff=abs(pub * rel), rel_diff=rel))
    return pd.DataFrame(rows)


def consistency(passed=True):
    return pd.DataFrame({"area": [1, 1], "condition": ["cond1", "cond4"], "equation": ["", ""],
                         "max_residual": [3e-5, 0.0], "printed_precision": [5e-5, 0.05], "passed": [passed, True]})


def certificates(theorem: int, gamma_sep: float, gamma: float):
    base = {"theorem": theorem, "formulation": {"Cx": "identity", "Ce": "identity", "objective": "min_t"}}
    return {"integrated": {**base, "parameters": {"gamma": gamma, "eps1": 0.01, "eps2": 0.01}},
            "separated": {**base, "parameters": {"gamma": gamma_sep}}}


def tables(names=("alpha", "beta")):
    a, b = names
    gains = pd.DataFrame({"design": list(DESIGNS)})
    formulations = pd.DataFrame({"variant": ["as_printed", "interactions_as_uncertainty", "interactions_as_uncertainty",
                                             "decoupled"],
                                 "Cx": ["identity", "identity", "frequency", "identity"],
                                 "Ce": ["identity", "identity", "frequency", "identity"],
                                 "t_star": [1e-4, 2e-3, -0.1, -0.5], "certified": [False, False, True, True]})
    t = {a: dict(gains=gains, consistency=consistency(), eigenvalues=eigenvalues(strip=False),
                 verification=verification(7.5, {"published": 2.0, "integrated": 2.0, "separated": 1.8}),
                 formulations=formulations, metrics=metrics(), gain_comparison=gain_comparison(0.05),
                 certificates=certificates(2, 7.5, 7.5)),
         b: dict(gains=gains, consistency=consistency(), eigenvalues=eigenvalues(strip=True),
                 verification=verification(1.0, {"published": 4.4, "integrated": 0.5, "separated": 0.9}),
                 formulations=formulations,
                 metrics=metrics(scale={"published": 0.2, "integrated": 0.2, "separated": 0.4}),
                 gain_comparison=gain_comparison(0.5), certificates=certificates(3, 1.0, 1.0))}
    for c in t.values():
        for name in ("robustness", "sensitivity", "feasible_set", "readings"):
            c.setdefault(name, None)
    return t
