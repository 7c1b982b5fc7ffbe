"""The checks of the responses: performance with effort at equal gamma or matched effort (C10, C11, C20:
metrics.csv, the certificates), the methods compared on their trade-off fronts (the same claims' method
readings: fronts.csv), and Case 2 against Case 1 (C12: metrics.csv of both paper cases)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..simulation.metrics import wide
from .protocol import NOT_CHECKABLE, NOT_REPRODUCED, REPRODUCED, verdict
from .tables import (INTEGRATED, MATCHED, PUBLISHED, SEPARATED, designs_of, integrated_strategy, missing,
                     paper_case, safe_ratio, table)

#: Efforts that differ by more than this factor call for the matched-effort comparison (Issue 8 item 5).
EFFORT_RATIO = 2.0


# --------------------------------------------------------------------------- performance with effort (C10, C11, C20)

C10_CHECK = ("metrics.csv, per area and load step, df and dPtie: 2 % settling time with the band shared by every "
             "design (2 % of the printed gains' peak), peak |y|, zero crossings; passes when the design settles "
             "no later, peaks no higher and crosses zero no more often than the baseline in every cell; effort "
             f"(largest peak |u|, largest peak |du/dt|, total int u^2 dt) beside; the matched-effort row is needed "
             f"where peak |u| or peak |du/dt| differ by more than {EFFORT_RATIO:g}x")
C11_CHECK = ("metrics.csv: total ITAE (over areas and steps) and largest peak of df, dPtie and ACE; passes when "
             "the design's ITAE is smaller and its largest peak no larger than the baseline's for every signal; "
             "effort (largest peak |u|, largest peak |du/dt|, total int u^2 dt) beside; the matched-effort row is "
             f"needed where peak |u| or peak |du/dt| differ by more than {EFFORT_RATIO:g}x")
C20_CHECK = ("the same design in both paper cases: C10's check in the Theorem 2 case and C11's in the Theorem 3 case "
             "under this reading; passes when both pass")


#: wide(metrics) per long table object: one ledger reads the same metrics.csv ~30 times (measured:
#: 140 pivots of 6 ms in five ledgers of the claims tests). Keyed by identity, checked on use.
_WIDE: dict[int, tuple[pd.DataFrame, pd.DataFrame]] = {}


def _metrics(t, case) -> pd.DataFrame | None:
    """The case's metrics table, one column per metric (readers select from it, never modify it)."""
    m = table(t, case, "metrics")
    if m is None or m.empty:
        return None
    if "metric" not in m.columns:
        return m
    hit = _WIDE.get(id(m))
    if hit is None or hit[0] is not m:
        if len(_WIDE) >= 8:
            _WIDE.pop(next(iter(_WIDE)))
        hit = _WIDE[id(m)] = (m, wide(m))
    return hit[1]


def effort(m: pd.DataFrame, d: str) -> dict[str, float] | None:
    """Largest peak |u|, largest peak |du/dt| (over areas and steps) and total int u^2 dt of one design."""
    u = m[(m["design"] == d) & (m["signal"] == "u")] if "signal" in m else m.iloc[0:0]
    if u.empty or not {"peak", "peak_rate", "integral_u2"} <= set(u.columns):
        return None
    return {"peak": float(u["peak"].max()), "peak_rate": float(u["peak_rate"].max()),
            "integral_u2": float(u["integral_u2"].sum())}


def _effort_text(ea, eb, d, base) -> tuple[str, float]:
    if ea is None or eb is None:
        return "effort: no u metrics", math.nan
    r = max(max(safe_ratio(ea[k], eb[k]), safe_ratio(eb[k], ea[k])) for k in ("peak", "peak_rate"))
    return (f"effort {d} vs {base}: peak |u| {ea['peak']:.3g} vs {eb['peak']:.3g} pu, peak |du/dt| "
            f"{ea['peak_rate']:.3g} vs {eb['peak_rate']:.3g} pu/s, int u^2 {ea['integral_u2']:.3g} vs "
            f"{eb['integral_u2']:.3g} pu^2 s (ratio {r:.3g}x)"), r


def _performance(t, case, rd, d, compare) -> tuple[str, str]:
    m = _metrics(t, case)
    if m is None:
        return missing("metrics.csv", case)
    have = set(m["design"])
    if d not in have:
        return f"{case}: no metrics of {d}", NOT_CHECKABLE
    if rd.label == "matched effort":
        eq_text, ratio = _effort_text(effort(m, d), effort(m, SEPARATED), d, SEPARATED) \
            if SEPARATED in have else ("no separated metrics", math.nan)
        if MATCHED in have:
            base = MATCHED
        elif ratio <= EFFORT_RATIO:
            # efforts already within the factor: the equal-gamma baseline is a matched-effort one, so its
            # comparison is this reading's answer, not a missing design
            text, ok = compare(m, d, SEPARATED)
            return (f"{case}: efforts within {EFFORT_RATIO:g}x, so the equal-gamma baseline '{SEPARATED}' is "
                    f"already at matched effort and its comparison stands: {text}; {eq_text}; "
                    f"{gamma_text(t, case, d, SEPARATED)}"), (NOT_CHECKABLE if ok is None else verdict(ok))
        else:
            need = "efforts differ by more than 2x" if ratio > EFFORT_RATIO else "effort unknown"
            return f"{case}: no design named {MATCHED} ({need}; {eq_text})", NOT_CHECKABLE
    else:
        base = SEPARATED
        if base not in have:
            return f"{case}: no design named {base}", NOT_CHECKABLE
    text, ok = compare(m, d, base)
    eff, _ = _effort_text(effort(m, d), effort(m, base), d, base)
    text = f"{case}: {text}; {eff}; {gamma_text(t, case, d, base)}"
    return text, (NOT_CHECKABLE if ok is None else verdict(ok))


def design_gamma(t, case, d) -> float | None:
    """The gamma a design was certified at (its certificate), None without one (the printed gains)."""
    cert = ((t.get(case) or {}).get("certificates") or {}).get(d)
    g = (cert or {}).get("parameters", {}).get("gamma") if isinstance(cert, dict) else None
    return float(g) if isinstance(g, (int, float)) else None


def gamma_text(t, case, d, base) -> str:
    def one(x):
        g = design_gamma(t, case, x)
        return f"{x} {g:.4g}" if g is not None else f"{x} {'printed' if x == PUBLISHED else 'unknown'}"
    return f"gamma: {one(d)}, {one(base)}"


def _cells(m, d, base, sig):
    s = m[m["signal"] == sig]
    a = s[s["design"] == d].set_index(["area", "step"])
    b = s[s["design"] == base].set_index(["area", "step"]).reindex(a.index)
    return a, b


def _compare_damping(m, d, base):
    parts, ok = [], True
    for sig in ("df", "dPtie"):
        a, b = _cells(m, d, base, sig)
        n = len(a)
        if not n or b["peak"].isna().any():
            return f"{sig}: cells of {d} and {base} do not pair", None
        ts_a, ts_b = a["settling_time"].fillna(np.inf).to_numpy(), b["settling_time"].fillna(np.inf).to_numpy()
        faster = int(np.sum(ts_a <= ts_b))
        smaller = int(np.sum(a["peak"].to_numpy() <= b["peak"].to_numpy()))
        fewer = int(np.sum(a["zero_crossings"].to_numpy() <= b["zero_crossings"].to_numpy()))
        parts.append(f"{sig}: {d} settles no later in {faster}/{n}, peak no larger in {smaller}/{n}, no more zero "
                     f"crossings in {fewer}/{n} (area x step); total ITAE {a['itae'].sum():.3g} vs "
                     f"{b['itae'].sum():.3g}")
        ok &= faster == n and smaller == n and fewer == n
    return "; ".join(parts), ok


def _compare_itae(m, d, base):
    parts, ok = [], True
    for sig in ("df", "dPtie", "ACE"):
        s = m[m["signal"] == sig]
        a, b = s[s["design"] == d], s[s["design"] == base]
        if a.empty or b.empty:
            return f"{sig}: no metrics", None
        ia, ib = a["itae"].sum(), b["itae"].sum()
        pa, pb = a["peak"].max(), b["peak"].max()
        parts.append(f"{sig}: ITAE {ia:.3g} vs {ib:.3g}, max peak {pa:.3g} vs {pb:.3g}")
        ok &= bool(ia < ib and pa <= pb)
    return "; ".join(parts) + f" ({d} vs {base})", ok


def damped_faster(t, case, rd, d):
    return _FRONT_READINGS[rd.label](t, case, rd, d) if rd.label in _FRONT_READINGS else \
        _performance(t, case, rd, d, _compare_damping)


def better_itae(t, case, rd, d):
    return _FRONT_READINGS[rd.label](t, case, rd, d) if rd.label in _FRONT_READINGS else \
        _performance(t, case, rd, d, _compare_itae)


def superiority(t, case, rd, d):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None:
        return "needs a Theorem 2 and a Theorem 3 case", NOT_CHECKABLE
    v1 = damped_faster(t, c1, rd, d)[1]
    v2 = better_itae(t, c2, rd, d)[1]
    said = {REPRODUCED: "passes", NOT_REPRODUCED: "fails"}     # neutral words: the row may be scope paper or ours
    msg = f"{c1} (C10's check): {said.get(v1, v1)}; {c2} (C11's check): {said.get(v2, v2)}"
    if NOT_CHECKABLE in (v1, v2):
        return msg, NOT_CHECKABLE
    return msg, verdict(v1 == v2 == REPRODUCED)


def superiority_designs(t, case, rd):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None:
        return [""]
    return [d for d in integrated_strategy(t, c1, rd) if d in designs_of(t, c2)]


# --------------------------------------------------------------------------- Case 2 vs Case 1 (C12)

C12_CHECK = ("metrics.csv of the Theorem 2 and Theorem 3 cases: first verifies that their first load step is the same "
             "(every area's increment, non-zero), else not checkable; then, for the area with the largest increment, "
             "peak |df| and 2 % settling of df after that step, Case 2 over Case 1 (a response not settled within "
             "its window settles later than the window's length, no more is known: the settling ratio is then "
             "bounded on one side and decides only where the bound does, else not checkable, unless the peak "
             "ratio already fails; each case's band is 2 % of its own printed gains' peak, so a smaller printed "
             "peak in Case 2 makes its band tighter and the settling ratio conservative); peak |u| of both cases beside (peak |du/dt| is not "
             "compared across cases: it is grid-limited and the cases' grids differ)")


def first_step(m: pd.DataFrame) -> dict[int, float] | None:
    """{area: load increment (pu)} of step 1, from metrics.csv's d rows (None without them)."""
    if "signal" not in m or "increment" not in m:
        return None
    d = m[(m["signal"] == "d") & (m["step"] == 1)]
    if d.empty:
        return None
    d = d[d["design"] == d["design"].iloc[0]]
    return {int(a): float(v) for a, v in zip(d["area"], d["increment"])}


def case2_vs_case1(t, case, rd, d):
    c1, c2 = paper_case(t, 2), paper_case(t, 3)
    if c1 is None or c2 is None or not d:
        return "needs a Theorem 2 and a Theorem 3 case with common designs", NOT_CHECKABLE
    m1, m2 = _metrics(t, c1), _metrics(t, c2)
    if m1 is None or m2 is None:
        return "metrics.csv missing", NOT_CHECKABLE
    s1, s2 = first_step(m1), first_step(m2)
    if s1 is None or s2 is None:
        return "metrics.csv records no load increments", NOT_CHECKABLE
    if s1.keys() != s2.keys() or any(not math.isclose(s1[k], s2[k], rel_tol=1e-12, abs_tol=0.0) for k in s1):
        return f"assumption fails: first load step differs ({c1}: {s1}, {c2}: {s2})", NOT_CHECKABLE
    area = max(s1, key=lambda k: abs(s1[k]))
    if s1[area] == 0 or not math.isfinite(s1[area]):
        return f"assumption fails: the first load step is {s1[area]} pu in every area", NOT_CHECKABLE

    def cell(m):
        r = m[(m["design"] == d) & (m["signal"] == "df") & (m["step"] == 1) & (m["area"] == area)]
        return None if r.empty else r.iloc[0]

    a, b = cell(m1), cell(m2)
    if a is None or b is None:
        return f"no df metrics of {d} in both cases", NOT_CHECKABLE
    if a["peak"] == 0:
        return f"{c1}: peak |df_{area}| of {d} is 0", NOT_CHECKABLE
    pk = safe_ratio(float(b["peak"]), float(a["peak"]))
    greatly = rd.label.startswith("greatly")

    def passes(r: float) -> bool:
        return r <= 0.5 if greatly else r < 1.0
    settle, st_text = _settling_ratio(a, b, passes)
    eff_1, eff_2 = effort(m1, d), effort(m2, d)
    # peak |du/dt| is left out here: it is grid-limited and the two cases are archived on different grids
    eff = (f"; effort {c1} -> {c2}: peak |u| {eff_1['peak']:.3g} -> {eff_2['peak']:.3g} pu" if eff_1 and eff_2
           else "; effort: no u metrics")
    text = (f"{d}: first step {s1[area]:+g} pu in area {area} in both cases; Case 2 over Case 1: peak "
            f"|df_{area}| x{pk:.3g}, 2 % settling {st_text}" + eff)
    if not passes(pk):
        return text + f" (the peak ratio fails {'<= 1/2' if greatly else '< 1'}, which decides: both must pass)", \
            NOT_REPRODUCED
    if settle is None:
        return text, NOT_CHECKABLE
    return text, verdict(settle)


def _settling_ratio(a, b, passes) -> tuple[bool | None, str]:
    """Whether the settling ratio Case 2 / Case 1 passes, and its text; None when it cannot be told.

    A response that never enters the band within its window settles later than the window's length
    after the step, no more is known: the ratio is then bounded on one side only, and decides only
    when that bound does (Case 1 settled at 67 s, Case 2 not within its 10 s window: not comparable)."""
    def window(r) -> float:
        try:
            w = float(r["window_end"]) - float(r["step_time"])
        except (KeyError, TypeError, ValueError):
            return math.nan
        return w if math.isfinite(w) else math.nan

    ts1 = float(a["settling_time"]) if pd.notna(a["settling_time"]) else math.inf
    ts2 = float(b["settling_time"]) if pd.notna(b["settling_time"]) else math.inf
    w1, w2 = window(a), window(b)
    if math.isfinite(ts1) and math.isfinite(ts2):
        st = safe_ratio(ts2, ts1)
        return passes(st), f"{ts1:.3g} s -> {ts2:.3g} s (x{st:.3g})"
    if not math.isfinite(ts1) and not math.isfinite(ts2):
        return None, (f"not settled in either case (Case 1 > {w1:.3g} s, Case 2 > {w2:.3g} s): not comparable")
    if math.isfinite(ts1):          # Case 2 unsettled: ratio > w2 / ts1
        lo = w2 / ts1 if ts1 > 0 else math.inf
        if math.isfinite(lo) and not passes(lo):
            return False, f"{ts1:.3g} s -> not settled within {w2:.3g} s (x > {lo:.3g})"
        return None, f"{ts1:.3g} s -> not settled within {w2:.3g} s (x > {lo:.3g}: not decided)"
    hi = ts2 / w1 if w1 > 0 else math.nan      # Case 1 unsettled: ratio < ts2 / w1
    if math.isfinite(hi) and passes(hi):
        return True, f"not settled within {w1:.3g} s -> {ts2:.3g} s (x < {hi:.3g})"
    return None, f"not settled within {w1:.3g} s -> {ts2:.3g} s (x < {hi:.3g}: not decided)"


# --------------------------------------------------------------------------- the methods compared on their fronts (C10, C11, C20)

#: Effort measures a front reading can be read at (fronts.csv metric, in words); the first is the
#: reading's, the others say how the verdict moves when the measure moves. Peak |du/dt| first: the
#: governor's rate is what limits an LFC loop (generation rate constraints are on dP/dt), and it grows
#: with the controller's strength. Not int (u - d)^2 dt, which the first version of this study put first:
#: measured, on the separated front it falls as the caps rise (0.059 -> 0.039 pu^2 s, Case 1: a stronger
#: controller brings u to d sooner), so it orders designs by speed, not by effort, and every front
#: collapses to one point in it; its verdict is printed beside, with max ||K_i||.
FRONT_EFFORTS = (("peak_du_dt", "peak |du/dt|"), ("int_u_minus_d_sq", "transient effort sum_i int (u_i - d_i)^2 dt"),
                 ("max_norm_K", "max ||K_i||"))
#: Points of the shared effort range at which two fronts are compared (log-spaced).
FRONT_SAMPLES = 25
#: Relative ITAE difference two fronts (or a design and a front) must exceed to be told apart: the
#: fronts' designs are boundary optima of min-gamma problems, and they move with the floating-point
#: path. Measured (bench/results/spread.csv, Case 1, default vs OPENBLAS_CORETYPE=Sandybridge): the
#: integrated front's ITAE ratio to the separated one went from 0.963-0.993 to 0.970-1.01 (the seeded
#: designs' ITAE moved 1.1 %, their peak |du/dt| 5.6 %), and "holds" became "fails". 0.05 is 3x the
#: largest movement of the ratio (0.017), the factor every tolerance of the reference takes. Within it
#: the comparison is "not checkable" (not resolved), on every path alike.
FRONT_RESOLUTION = 0.05
FRONT_CHECK = ("fronts.csv (pipeline/studies/fronts.py): each method's family of min-gamma designs under caps on its "
               "controllers' gain bounds; the front = the lower envelope of total ITAE of df against the effort "
               "measure (a point counts at every effort at or above its own), log-linear between points")
DECAY_CHECK = ("fronts.csv family decay: each method's design of smallest gamma with every controller and observer "
               "eigenvalue left of -alpha; passes when, at every alpha both methods certify, the integrated design's "
               "total ITAE of df is lower and its largest peak no larger")
GAMMA_MIN_CHECK = ("fronts.csv and the certificates: the smallest gamma each method certified on any of its designs "
                   "(integrated: on the true loop, Eq. (14); separated: on its area problems, per area)")


def _fronts(t, case) -> pd.DataFrame | None:
    f = table(t, case, "fronts")
    if f is None or "family" not in f:
        return None
    keys = ["method", "family", "point"]
    w = f.pivot_table(index=keys, columns="metric", values="value", aggfunc="first").reset_index()
    return w


def _envelope(pts: pd.DataFrame, x: str) -> tuple[np.ndarray, np.ndarray]:
    """(efforts, ITAE) of the front's lower envelope: points sorted by effort, each kept only if its ITAE
    is below every point of smaller effort (a stronger design that is no better is dominated)."""
    p = pts[np.isfinite(pts[x]) & np.isfinite(pts["itae_df"]) & (pts[x] > 0) & (pts["itae_df"] > 0)]
    p = p.sort_values(x)
    xs, ys, best = [], [], math.inf
    for xv, yv in zip(p[x], p["itae_df"]):
        if yv < best:
            xs.append(float(xv))
            ys.append(float(yv))
            best = yv
    return np.asarray(xs), np.asarray(ys)


def _front_at(xs: np.ndarray, ys: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The envelope at efforts x: log-linear between its points; NaN outside [xs[0], xs[-1]]."""
    if len(xs) == 0:
        return np.full(np.shape(x), np.nan)
    if len(xs) == 1:
        return np.where(np.isclose(x, xs[0], rtol=1e-9), ys[0], np.nan)
    out = np.exp(np.interp(np.log(x), np.log(xs), np.log(ys), left=np.nan, right=np.nan))
    return out


def _front_points(w: pd.DataFrame, method: str) -> pd.DataFrame:
    """A method's front: its min-gamma designs under caps (the integrated method's also those seeded from
    the separated front, which span the baseline's effort range)."""
    fam = ("gamma_cap", "seeded") if method == INTEGRATED else ("gamma_cap",)
    return w[(w["method"] == method) & (w["family"].isin(fam)) & (w["designed"] > 0)]


def front_dominance_text(w: pd.DataFrame, subject: pd.DataFrame, x: str) -> tuple[str, bool | None]:
    """The subject (a front, or one design) against the separated front at equal effort ``x``."""
    sx, sy = _envelope(_front_points(w, SEPARATED), x)
    if len(subject) == 1:
        xv, yv = float(subject[x].iloc[0]), float(subject["itae_df"].iloc[0])
        yb = float(_front_at(sx, sy, np.array([xv]))[0])
        if not np.isfinite(yb):
            rng = f"[{sx.min():.3g}, {sx.max():.3g}]" if len(sx) else "empty"
            return f"effort {xv:.3g} outside the separated front's range {rng}", None
        ok = _resolved(np.array([yv / yb]))
        return (f"ITAE {yv:.3g} vs the separated front's {yb:.3g} at effort {xv:.3g}"
                + ("" if ok is not None else f" (within the resolution {FRONT_RESOLUTION:g})")), ok
    ix, iy = _envelope(subject, x)
    if not len(ix) or not len(sx):
        return "a front with no certified point", None
    lo, hi = max(ix.min(), sx.min()), min(ix.max(), sx.max())
    if not lo < hi:
        return (f"no shared effort range (integrated [{ix.min():.3g}, {ix.max():.3g}], separated "
                f"[{sx.min():.3g}, {sx.max():.3g}])"), None
    xg = np.exp(np.linspace(np.log(lo), np.log(hi), FRONT_SAMPLES))
    a, b = _front_at(ix, iy, xg), _front_at(sx, sy, xg)
    r = a / b
    below = int(np.count_nonzero(r < 1 - FRONT_RESOLUTION))
    above = int(np.count_nonzero(r > 1 + FRONT_RESOLUTION))
    ok = _resolved(r)
    text = (f"shared effort range [{lo:.3g}, {hi:.3g}]: integrated front below the separated one by more than "
            f"{FRONT_RESOLUTION:g} at {below}/{len(xg)} sampled efforts, above it by more than that at {above} "
            f"(ITAE ratio integrated/separated {np.nanmin(r):.3g} to {np.nanmax(r):.3g})"
            + ("" if ok is not None else ": not resolved"))
    return text, ok


def _resolved(ratio: np.ndarray) -> bool | None:
    """True when every ITAE ratio (subject / separated) is below 1 - ``FRONT_RESOLUTION``, False when any
    is above 1 + it (worse somewhere, beyond the resolution), else None (not resolved)."""
    if np.all(ratio < 1 - FRONT_RESOLUTION):
        return True
    if np.any(ratio > 1 + FRONT_RESOLUTION):
        return False
    return None


def front_dominance(t, case, rd, d):
    """Reading (a): the integrated method's front (design ``integrated``) or a single design (the printed
    gains, the rule design) against the separated front at equal effort, in the reading's effort measure
    first and the others beside it."""
    w = _fronts(t, case)
    if w is None:
        return missing("fronts.csv", case)
    if d == INTEGRATED:
        subject, what = _front_points(w, INTEGRATED), "the integrated method's front"
    elif d == PUBLISHED:
        subject, what = w[(w["method"] == PUBLISHED) & (w["family"] == "rule")], "the printed gains"
    else:
        return f"{case}: {d} is not on the fronts (only the methods and the printed gains are)", NOT_CHECKABLE
    parts, verdicts = [], []
    for x, words in FRONT_EFFORTS:
        text, ok = front_dominance_text(w, subject, x)
        parts.append(f"{words}: {text}")
        verdicts.append(ok)
    msg = f"{case}, {what} vs the separated front: " + "; ".join(parts)
    ok = verdicts[0]
    return msg, (NOT_CHECKABLE if ok is None else verdict(ok))


def equal_decay(t, case, rd, d):
    """Reading (b): at each decay rate alpha both methods certify, integrated lower ITAE and no larger peak."""
    w = _fronts(t, case)
    if w is None:
        return missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the decay family compares the methods (design integrated), not {d}", NOT_CHECKABLE
    f = w[w["family"] == "decay"]
    knob = table(t, case, "fronts")
    alphas = knob[knob["family"] == "decay"].groupby("point")["knob"].first()
    parts, oks = [], []
    for p, alpha in alphas.items():
        a = f[(f["method"] == INTEGRATED) & (f["point"] == p)]
        b = f[(f["method"] == SEPARATED) & (f["point"] == p)]
        if a.empty or b.empty or not (a["designed"].iloc[0] > 0 and b["designed"].iloc[0] > 0):
            parts.append(f"alpha {alpha:g}: not both designed")
            continue
        ia, ib = float(a["itae_df"].iloc[0]), float(b["itae_df"].iloc[0])
        pa, pb = float(a["peak_df"].iloc[0]), float(b["peak_df"].iloc[0])
        oks.append(ia < ib and pa <= pb)
        parts.append(f"alpha {alpha:g}: ITAE {ia:.3g} vs {ib:.3g}, peak {pa:.3g} vs {pb:.3g} "
                     f"(gamma {float(a['gamma'].iloc[0]):.4g} vs {float(b['gamma'].iloc[0]):.4g})")
    msg = f"{case}: " + "; ".join(parts)
    return msg, (NOT_CHECKABLE if not oks else verdict(all(oks)))


def equal_effort(t, case, rd, d):
    """Reading (c): the integrated rule design against the separated front at the rule design's own effort
    (and the separated rule design against the integrated front, where it is in range)."""
    w = _fronts(t, case)
    if w is None:
        return missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the equal-effort reading compares the rule designs on the fronts, not {d}", NOT_CHECKABLE
    x, words = FRONT_EFFORTS[0]
    ri = w[(w["method"] == INTEGRATED) & (w["family"] == "rule")]
    rs = w[(w["method"] == SEPARATED) & (w["family"] == "rule")]
    t1, ok = front_dominance_text(w, ri, x)
    ix, iy = _envelope(_front_points(w, INTEGRATED), x)
    if len(rs):
        xv = float(rs[x].iloc[0])
        yi = float(_front_at(ix, iy, np.array([xv]))[0])
        t2 = (f"the separated rule design: ITAE {float(rs['itae_df'].iloc[0]):.3g} vs the integrated front's "
              f"{yi:.3g} at effort {xv:.3g}" if np.isfinite(yi) else
              f"the separated rule design's effort {xv:.3g} is outside the integrated front's range")
    else:
        t2 = "no separated rule design"
    return f"{case}, {words}: the integrated rule design: {t1}; {t2}", (NOT_CHECKABLE if ok is None else verdict(ok))


def smallest_gamma(t, case, rd, d):
    """Reading (d), the paper's own index: each method's smallest certified gamma over its designs."""
    w = _fronts(t, case)
    if w is None:
        return missing("fronts.csv", case)
    if d != INTEGRATED:
        return f"{case}: the smallest-gamma reading compares the methods, not {d}", NOT_CHECKABLE
    g = {}
    for m in (INTEGRATED, SEPARATED):
        s = w[(w["method"] == m) & (w["designed"] > 0)]["gamma"]
        s = s[np.isfinite(s)]
        g[m] = float(s.min()) if len(s) else math.nan
    if not all(np.isfinite(v) for v in g.values()):
        return f"{case}: a method with no certified design", NOT_CHECKABLE
    return (f"{case}: smallest certified gamma integrated {g[INTEGRATED]:.4g} (true loop) vs separated "
            f"{g[SEPARATED]:.4g} (per area)"), verdict(g[INTEGRATED] < g[SEPARATED])


#: The readings of C10, C11 and C20 read off the fronts, by label (``claims``).
_FRONT_READINGS = {"front dominance": front_dominance, "equal decay": equal_decay, "equal effort on the fronts":
                   equal_effort, "smallest gamma": smallest_gamma}

