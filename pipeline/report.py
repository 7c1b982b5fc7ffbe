"""The reviewer's report ``artifacts/report.md`` and the claims ledger ``claims.csv``.

Everything in the report is read from artifact tables written by earlier
stages; nothing here computes a result.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from .artifacts import provenance, write_csv, write_text
from .cases import Case
from .claims import NOT_CHECKABLE, REPRODUCED, ledger, load_tables
from .protocol import counts as claim_counts
from .metrics import wide


def _md_table(df: pd.DataFrame, floatfmt: str = "{:.4g}") -> str:
    if df is None or df.empty:
        return "_(none)_\n"
    cols = list(df.columns)
    out = ["| " + " | ".join(str(c).replace("|", "\\|") for c in cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, (float, np.floating)):
                cells.append("" if np.isnan(v) else floatfmt.format(v))
            else:
                cells.append(str(v).replace("|", "\\|"))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def _read(path: Path, demote: int = 3) -> str:
    """A markdown fragment with its headings pushed ``demote`` levels down, to nest in a section."""
    if not path.exists():
        return ""
    return "\n".join("#" * demote + line if line.startswith("#") else line for line in path.read_text().splitlines())


def _gains_side_by_side(gains: pd.DataFrame) -> pd.DataFrame:
    k = gains[gains["matrix"] == "K"]
    wide = k.pivot_table(index=["area", "col"], columns="design", values="value").reset_index()
    wide = wide.rename(columns={"col": "entry"})
    wide.insert(1, "state", wide["entry"].map({1: "df", 2: "dPm", 3: "dPv", 4: "dPtie", 5: "intACE"}))
    return wide.drop(columns="entry")


def _gain_norms(gains: pd.DataFrame) -> pd.DataFrame:
    """||K_i||_2 and ||L_i||_2 per design and area (Frobenius of the 1x5 / 5x3 blocks)."""
    g = gains[gains["matrix"].isin(["K", "L"])]
    n = g.groupby(["design", "area", "matrix"], sort=False)["value"].apply(lambda v: float(np.sqrt((v ** 2).sum())))
    return n.unstack("matrix").reset_index().rename(columns={"K": "||K_i||", "L": "||L_i||"})


def _eig_summary(eig: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for (d, scope, system), g in eig.groupby(["design", "scope", "system"], sort=False):
        inside = g["inside"].astype(str)
        rows.append({"design": d, "scope": scope, "system": system,
                     "rightmost Re": g.loc[g["mode"].astype(str) != "conserved_tie_sum", "real"].max(),
                     "leftmost Re": g["real"].min(), "max |Im|": g["imag"].abs().max(),
                     "inside strip": "" if (inside == "").all() or (inside == "nan").all()
                     else f"{int((inside == 'True').sum())}/{len(g)}",
                     "conserved mode": int((g["mode"].astype(str) == "conserved_tie_sum").sum())})
    return pd.DataFrame(rows)


def _metrics_summary(m: pd.DataFrame) -> pd.DataFrame:
    s = m[m["signal"] == "df"]
    return s[["design", "area", "step", "step_time", "peak", "t_peak", "settling_time", "zero_crossings", "itae"]]


def _against_published(m: pd.DataFrame) -> pd.DataFrame:
    """Each design's df metrics over the published gains' response, per area and step."""
    s = m[m["signal"] == "df"].set_index(["area", "step"])
    pub = s[s["design"] == "published"]
    rows = []
    for d in [x for x in dict.fromkeys(s["design"]) if x != "published"]:
        o = s[s["design"] == d]
        pk = (o["peak"] / pub["peak"]).dropna()
        st = (o["settling_time"] / pub["settling_time"]).dropna()
        rows.append({"design": d, "peak |df| ratio, median": pk.median(), "min": pk.min(), "max": pk.max(),
                     "settling ratio, median": st.median() if len(st) else np.nan,
                     "settled (design / published)": f"{int(o['settled'].sum())}/{int(pub['settled'].sum())} "
                                                     f"of {len(o)}"})
    return pd.DataFrame(rows)


def _status_lines(claims: pd.DataFrame, cases: list[str]) -> list[str]:
    paper = claims[claims["scope"] == "paper"]

    def tag(*ids):
        vs = list(paper[paper["id"].isin(ids)]["verdict"])
        if not vs or all(x == NOT_CHECKABLE for x in vs):
            return "[not checkable]"
        checked = [x for x in vs if x != NOT_CHECKABLE]
        if all(x == REPRODUCED for x in checked):
            return "[Re]"
        return "[partly Re]" if any(x == REPRODUCED for x in checked) else "[not Re]"

    return [
        "- Table 1 (system parameters): input data, used as printed; transcription tested. [Re] (input)",
        f"- Case 1 gain list (Section 4.1): {tag('C03', 'C13')} (Theorem 2 as printed: C03; our gains vs printed: C13)",
        f"- Case 2 gain list (Section 4.2): {tag('C04', 'C14')} (C04, C14)",
        f"- Fig. 2 / Fig. 3 (Case 1 frequency / tie-line deviations): {tag('C10')} on the text's claim (C10); "
        "the published images are absent from the source",
        f"- Fig. 4 (Case 1 eigenvalues): {tag('C07')} (C07)",
        f"- Fig. 5 / Fig. 6 (Case 2 deviations): {tag('C11', 'C12')} (C11, C12)",
        f"- Fig. 7 (Case 2 eigenvalues in strips): {tag('C08')} (C08, per area and global)",
    ]


def build_report(cases: list[Case], out: Path, claims: pd.DataFrame) -> str:
    names = [c.name for c in cases]
    tables = load_tables(out, names)
    prov = provenance()
    counts = claim_counts(claims)  # the headline: scope paper only (protocol.counts)
    lines = ["# Replication report: Zhao & Lan, integrated decentralized observer and controller for LFC", "",
             "Generated by `make reproduce`; every number below is read from the artifact tables beside this "
             "file and was computed by this pipeline. Published numbers appear only as the reference they are "
             "compared with.", "",
             "## Status", "", *_status_lines(claims, names), "",
             f"Claims about the paper's printed results (scope paper): {counts.get(REPRODUCED, 0)} reproduced, "
             f"{counts.get('not reproduced', 0)} not reproduced, {counts.get(NOT_CHECKABLE, 0)} not checkable "
             "(`claims.csv`; scopes ours and beyond are counted apart there).", "",
             "## What was run", "",
             f"Python {prov['python']}; " + ", ".join(f"{k} {v}" for k, v in prov["packages"].items()) +
             f"; git commit {prov['git_commit']} (dirty: {prov['git_dirty']}); {prov['os']}.", "",
             "Case files: " + ", ".join(f"`{c.path.name}`" for c in cases) + ". Stages, their inputs' hashes and "
             "timings: `manifest.json`.", "",
             "## Claims ledger", "", _md_table(claims[["id", "scope", "reading", "design", "measured", "verdict"]]), ""]
    for c in cases:
        t = tables[c.name]
        d = out / c.name
        lines += [f"## {c.name}", "", f"Theorem {c.theorem}, gamma = {c.gamma:g}, eps1 = {c.eps1:g}, "
                  f"eps2 = {c.eps2:g}" + (f", control strip ({c.control_strip.a:g}, {c.control_strip.b:g}), "
                                          f"observer strip ({c.observer_strip.a:g}, {c.observer_strip.b:g})"
                                          if c.control_strip else "") + ".", ""]
        lines += ["### Findings", "", _read(d / "findings.md"), "", _read(d / "synthesis_findings.md"), "",
                  _read(d / "formulations_findings.md"), ""]
        lines += ["### Controller gains K_i, published vs reproduced", "", _md_table(_gains_side_by_side(t["gains"])),
                  "", "Size of the gains (a large K buys speed with control effort; the metrics below do not "
                  "charge for it):", "", _md_table(_gain_norms(t["gains"]), "{:.4g}"), ""]
        if t["gain_comparison"] is not None:
            g = t["gain_comparison"]
            summ = g.groupby([col for col in ("design", "matrix") if col in g.columns])["rel_diff"].agg(
                lambda s: s.abs().max()).reset_index().rename(columns={"rel_diff": "max |rel diff|"})
            lines += ["Largest relative difference from the published gains (`gain_comparison.csv`):", "",
                      _md_table(summ, "{:.1%}"), ""]
        lines += ["### cond1-cond4 for the printed gains", "", _md_table(t["consistency"]), "",
                  "### Eigenvalues against the strips", "", _md_table(_eig_summary(t["eigenvalues"])), ""]
        if t["verification"] is not None:
            lines += ["### Verification (independent of the LMIs)", "", _md_table(t["verification"]), ""]
        if t["formulations"] is not None:
            lines += ["### Formulation sweep", "", _md_table(t["formulations"]), ""]
        if t["metrics"] is not None:
            mw = wide(t["metrics"])  # metrics.csv is long (one value per row); these tables read it wide
            lines += ["### Our designs' responses against the published gains' response", "",
                      "Ratios of df metrics (our design / published gains), over areas and load steps; "
                      "1 means the same response.", "", _md_table(_against_published(mw), "{:.3g}"), "",
                      "### Frequency-deviation metrics per load step", "", _md_table(_metrics_summary(mw)),
                      ""]
        figs = sorted((d / "figures").glob("*.png"))
        if figs:
            lines += ["### Figures", ""] + [f"![{p.stem}]({c.name}/figures/{p.name})" for p in figs] + [""]
    return "\n".join(lines) + "\n"


def run(cases: list[Case], out: Path) -> list[Path]:
    """Stage: claims.csv and report.md from every case's artifacts."""
    out = Path(out)
    claims = ledger(load_tables(out, [c.name for c in cases]))
    return [write_csv(out / "claims.csv", claims), write_text(out / "report.md", build_report(cases, out, claims))]
