"""Robustness of fixed designs: the paper's promise (Theorems 2-3) and a parametric Monte Carlo.

Part 1, the paper's promise. Section 3.3: "Theorems 1 and 2 based on H-inf optimization can
ensure that the composite closed-loop system (14) is robustly asymptotically stable", and
Theorem 3 keeps that property with the strips. That is, the composite loop Eq. (14)

    x' = (A - B K) x + B K e + Delta A x + F d,   e' = (Psi A - L1 C) e + Psi Delta A x,

is "robustly asymptotically stable" with the area interactions Delta A x treated as uncertainty.
Checked on the GLOBAL loop for every design (printed gains, integrated, separated), with the
same readings for every design, by ``promise_rows`` (robustness_promise.csv: design, scope,
check, reading, value, comparison, limit, passed, note; scope ``paper`` for the rows on
Eq. (14), ``beyond`` for the others):

* ``composite_eq14``: eigenvalues of Eq. (14) (``closedloop.composite``) less the conserved
  tie-line mode (``eigen.conserved_mask``: left null vector w of [A + Delta A, B], w = sum_i
  dPtie_i, Section 2), max Re < 0;
* ``implemented``: the same for the loop as built (plant + observers (3) + u = -K xhat,
  ``closedloop.implemented``), which differs from Eq. (14) only by the printed gains' rounding;
* ``deltaA_scale``: Eq. (14) with Delta A -> s Delta A in both places it enters (the theorem's
  uncertainty), A fixed; the largest s* with every s in [0, s*] stable (grid of step
  ``S_STEP`` on [0, ``DA_CAP``], then bisection), read twice: stable beyond the nominal
  interactions (s* > 1) and stable between none and nominal (s* >= 1), plus max Re at
  s = 0, 0.5, 0.99, 1.01, 1.5. At s != 1 the sum of tie-line deviations is no
  longer conserved (A's diagonal tie entry 2 pi sum_j T_ij is not scaled, so w^T (A + s Delta A)
  = (1 - s) w^T A != 0) and every eigenvalue counts; at s = 1 the conserved mode is removed.
  Finding (measured, every design, both cases): the mode at 0 moves right for s > 1 (max Re
  ~ +0.02 at s = 1.01), so s* = 1 to the bisection tolerance: Delta A can be shrunk (s in [0, 1]
  is stable) but not grown by any amount. No gain can change this: it is the same conserved
  mode that makes Theorems 2 and 3 as printed infeasible (``obstruction.structural_obstruction``).
* ``tie_scale``: the physical version, T_ij -> s T_ij in A AND Delta A (the tie-line sum stays
  conserved and is removed exactly), designs fixed: the interval [s_lo, s_hi] around 1 on a
  log grid of [``TIE_LO``, ``TIE_HI``], edges bisected.

Part 2, beyond the paper (scope ``beyond``): a seeded parametric Monte Carlo with the gains
FIXED. Table 1 is perturbed uniformly and independently, M, D, T_ch, T_g by +-30 %, R by
+-20 % (every area), each tie line's T_ij by +-50 % (T_ij = T_ji kept: one factor per line);
beta is a controller setting, not a plant parameter, and is kept. ``N_DRAWS`` draws per case,
the SAME draws for every design (a draw's factors depend only on its index: seed
SeedSequence(SEED).spawn(...)[k], i.e. SeedSequence(SEED, spawn_key=(k,)), never on the worker
or chunk). Per draw and design, on the global loop of the perturbed plant with the design's
fixed observers and controllers (``closedloop.implemented``), conserved mode removed exactly
(projection on the orthogonal complement of [w; 0], the left null space, checked to 1e-9):

* ``stable``: max Re < 0 of the remaining 2n - 1 eigenvalues;
* ``hinf``: ||G_{z_c d}||_inf (``hinf.hinf_norm`` after ``hinf.remove_conserved``), z_c = C_x x
  + C_e e with the case file's C_x, C_e (one reading for every design; e = x - xhat = (I - H C) x
  - z), on the first ``N_HINF`` draws only (the norm costs ~33 ms with the bisection of today's
  ``hinf``; stated in robustness.csv, ``n_hinf``); inf for an unstable draw;
* ``peak_df`` and ``settling``: the response to the paper's FIRST load step (area 1, +0.1 pu at
  5 s, from rest) over its window (to the next step, 95 s in Case 1, 10 s in Case 2) on the
  case's own grid dt. peak_df = max_i max_t |df_i| (Hz); settling = max_i of the 2 % settling
  time of df_i (s after the step) with an ABSOLUTE band, the same for every design: 2 % of the
  printed gains' nominal peak |df_i| for that area and step; NaN (not settled) when the window's
  last sample is outside. Why only the first step: it is the one step every draw meets from
  rest (the later ones start from the residue of the earlier ones), and it needs one input
  column on a third (Case 1) or a sixth (Case 2) of the horizon's samples: measured, the whole
  schedule by superposition cost ~7 ms per evaluation (20 s per case), the first step ~1.4 ms.
  The response is evaluated in modal form, y(tau) = C V T diag((e^{lambda tau} - 1) / lambda)
  T^{-1} V^T B_d d (e^{lambda k dt} as a running product, conjugate pairs once), and checked
  against the exact block exponential (``simulate.step_maps``) at the peak and at the window
  end; a draw that disagrees by more than ``MODAL_RTOL`` of its peak is recomputed with
  ``simulate.exact_response`` (robustness.csv ``n_exact_fallback`` counts them; 0 in both
  cases). Against ``simulate.simulate`` on the nominal loop the modal samples agree to 1e-11
  of the peak (tests/studies/test_robustness.py).

Quantiles count an unstable draw as +inf (H-inf, peak, settling) and an unsettled one as +inf
(settling), with numpy's ``inverted_cdf`` (no interpolation between inf and finite values).

Deterministic margin: ``N_DIRECTIONS`` fixed sign vectors v (a seeded stream of their own),
perturbation factors 1 + s r v (r the half-widths above). Along each direction, the first
unstable s: a scan of s on a grid of step ``MARGIN_STEP`` up to ``S_CAP``, then bisection of the
first failing interval to ``BISECT_TOL`` (the scan guards against a stable set along a ray that
is not an interval, to the grid's resolution). margin_s = the minimum over the directions: the
largest s at which every direction is stable on all of [0, s]. S_CAP = 1.9 keeps every factor
>= 0.05 (T_ij at 1 - 0.5 s); ``margin_capped`` says every direction was stable up to the cap.
``vertex_fraction_stable``: the fraction of the directions' vertices of the Monte Carlo box
(s = 1) that are stable. One task per direction through ``runner.map_tasks``.

``run(case, outdir)`` is the stage: reads ``outdir/gains.csv`` (designs published, integrated,
separated; whichever are present) and from the case: system (Table 1), synthesis C_x/C_e,
simulation dt/horizon, disturbances. Writes robustness.csv, robustness_draws.csv,
robustness_promise.csv and figures/robustness.{png,svg}.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg as sla

from ..model import closedloop
from ..verify import eigen
from ..verify import hinf
from ..paper.cases import Case, System, first_step_window
from ..model.design import Design, from_frame
from ..simulation.metrics import settling_time
from ..model.plant import I_DF, N_STATES, Plant, build_plant, conserved_tie_mode
from ..model.outputs import case_choices, choice_label, output_matrix
from ..verify.readings import scaled_system
from ..infra.parallel import map_tasks
from ..simulation.simulate import Schedule, exact_response, ordered_designs, step_maps

SEED = 20260814
DIRECTION_STREAM = 1
N_DRAWS = 1000
N_HINF = 100
N_DIRECTIONS = 64
CHUNK = 50
#: Relative half-widths of the uniform perturbation (Section 4's Table 1 parameters).
AREA_RANGES = (("M", 0.30), ("D", 0.30), ("T_ch", 0.30), ("T_g", 0.30), ("R", 0.20))
TIE_RANGE = 0.50
BAND = 0.02
S_STEP = 0.05
MARGIN_STEP = 0.1
S_CAP = 1.9
DA_CAP = 2.0
TIE_LO, TIE_HI = 1.0 / 16, 16.0
BISECT_TOL = 1e-3
MODAL_RTOL = 1e-6
W_TOL = 1e-9
QUANTILES = (0.05, 0.5, 0.95)

#: What the stage reads (for its cache key): case-file fields, and artifacts of ``outdir``.
CASE_FIELDS = ("name", "system", "synthesis.Cx", "synthesis.Ce", "simulation.dt", "simulation.horizon",
               "disturbance")
INPUT_ARTIFACTS = ("gains.csv",)
ROBUSTNESS_NAME = "robustness.csv"
DRAWS_NAME = "robustness_draws.csv"
PROMISE_NAME = "robustness_promise.csv"
FIGURE_STEM = "robustness"


# --------------------------------------------------------------------------- parameter space

@dataclass(frozen=True)
class Space:
    """The perturbed parameters: names (``M_1``, ..., ``T_12``), relative half-widths, tie lines."""

    names: tuple[str, ...]
    half_width: np.ndarray
    ties: tuple[tuple[int, int], ...]   # zero-based (i, j), i < j, T_ij > 0

    @property
    def size(self) -> int:
        return len(self.names)


def parameter_space(system: System) -> Space:
    names, hw = [], []
    for i in range(system.n_areas):
        for key, r in AREA_RANGES:
            names.append(f"{key}_{i + 1}")
            hw.append(r)
    ties = tuple((i, j) for i in range(system.n_areas) for j in range(i + 1, system.n_areas) if system.T[i, j] > 0)
    for i, j in ties:
        names.append(f"T_{i + 1}{j + 1}")
        hw.append(TIE_RANGE)
    return Space(tuple(names), np.array(hw), ties)


def perturbed_system(system: System, space: Space, factors: np.ndarray) -> System:
    """Table 1 with every parameter multiplied by its factor (T_ij = T_ji kept)."""
    k = len(AREA_RANGES)
    areas = tuple(dataclasses.replace(a, **{key: getattr(a, key) * float(factors[k * i + m])
                                            for m, (key, _) in enumerate(AREA_RANGES)})
                  for i, a in enumerate(system.areas))
    T = system.T.copy()
    for (i, j), f in zip(space.ties, factors[k * system.n_areas:]):
        T[i, j] = T[j, i] = system.T[i, j] * float(f)
    return dataclasses.replace(system, areas=areas, T=T)


def draw_factors(seed: int, index: int, space: Space) -> np.ndarray:
    """Factors 1 + r u, u ~ U[-1, 1]^p, of draw ``index``: its own stream, whatever runs it."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    return 1.0 + space.half_width * rng.uniform(-1.0, 1.0, size=space.size)


def directions(seed: int, space: Space, count: int = N_DIRECTIONS) -> np.ndarray:
    """``count`` fixed sign vectors (count, p), from a stream separate from the draws'."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, DIRECTION_STREAM]))
    return rng.choice(np.array([-1.0, 1.0]), size=(count, space.size))


# --------------------------------------------------------------------------- the loop, reduced

def conserved_basis(plant: Plant) -> np.ndarray:
    """[w; 0] (2n x k) for the (x, z) loop: w^T x' = 0 whatever u (w^T (A + dA) = 0, w^T B = 0)."""
    W = conserved_tie_mode(plant)
    return np.vstack([W, np.zeros_like(W)])


def reduced(M: np.ndarray, Bd: np.ndarray, Wz: np.ndarray,
            V: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(V^T M V, V^T B_d, V), V spanning span(Wz)-perp: exact when Wz^T M = 0 and Wz^T B_d = 0
    (checked; ValueError otherwise). ``V`` may be passed when several loops share one plant."""
    r = max(np.abs(Wz.T @ M).max(), np.abs(Wz.T @ Bd).max())
    if r > W_TOL * max(1.0, np.abs(M).max()):
        raise ValueError(f"the tie-line sum is not conserved by this loop (max |W^T M| = {r:.2e})")
    V = sla.null_space(Wz.T) if V is None else V
    return V.T @ M @ V, V.T @ Bd, V


def output_maps(plant: Plant, design: Design, Cx: np.ndarray, Ce: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(C_df, C_z) on the (x, z) state: df_i rows, and z_c = (C_x + C_e (I - H C)) x - C_e z."""
    n = plant.A.shape[0]
    Cdf = np.zeros((plant.n_areas, 2 * n))
    Cdf[np.arange(plant.n_areas), np.arange(plant.n_areas) * N_STATES + I_DF] = 1.0
    HC = design.blk("H") @ plant.C
    Cz = np.hstack([Cx + Ce @ (np.eye(n) - HC), -Ce])
    return Cdf, Cz


@dataclass(frozen=True)
class StepWindow:
    """The first load step: d (pu per area), its time (s), samples tau_k = k dt, k < n_samples."""

    d: np.ndarray
    time: float
    dt: float
    n_samples: int


def first_step(case: Case) -> StepWindow:
    w = first_step_window(case)
    # a window that runs to the horizon includes the horizon's sample
    n = int(round((w["end"] - w["time"]) / w["dt"])) + (1 if w["to_horizon"] else 0)
    return StepWindow(d=np.asarray(w["d"], dtype=float), time=w["time"], dt=w["dt"], n_samples=n)


def step_response(Ar: np.ndarray, br: np.ndarray, Cr: np.ndarray, win: StepWindow,
                  modes: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, bool]:
    """y(tau_k) (n_samples, rows of Cr) of xi' = Ar xi + br, xi(0) = 0; Ar Hurwitz.

    Modal form, checked against the block exponential at the peak and the window end; recomputed
    exactly (``simulate.exact_response``) if off by more than MODAL_RTOL of the peak. Returns
    (y, exact_fallback_used).
    """
    tau = np.arange(win.n_samples) * win.dt
    lam, T = np.linalg.eig(Ar) if modes is None else modes
    # LAPACK returns complex eigenvalues in exact conjugate pairs: keep Im >= 0 and count the
    # Im > 0 ones twice (2 Re), half the work on the (K, m) grid
    keep = lam.imag >= 0
    w = np.where(lam.imag[keep] > 0, 2.0, 1.0)
    lk = lam[keep]
    R = (np.linalg.solve(T, br)[keep] / lk * w)[:, None] * (Cr @ T[:, keep]).T
    # e^{lambda k dt} as a running product: ~5x cheaper than exp on the (K, m) grid; a product of
    # |z| < 1 factors loses ~K eps relative (and is checked below against expm)
    P = np.empty((win.n_samples, lk.size), dtype=complex)
    P[0] = 1.0
    np.cumprod(np.broadcast_to(np.exp(lk * win.dt), (win.n_samples - 1, lk.size)), axis=0, out=P[1:])
    y = (P @ R).real - R.sum(axis=0).real
    scale = np.abs(y).max()
    ok = np.isfinite(scale)
    if ok:
        k_peak = int(np.argmax(np.abs(y).max(axis=1)))
        for k in {k_peak, win.n_samples - 1}:
            _, G = step_maps(Ar, br[:, None], tau[k])
            if np.abs(Cr @ G[:, 0] - y[k]).max() > MODAL_RTOL * max(scale, 1e-300):
                ok = False
                break
    if ok:
        return y, False
    s = exact_response(Ar, br[:, None], win.dt, win.n_samples - 1, Schedule(np.array([0.0]), np.ones((1, 1))))
    return s @ Cr.T, True


# --------------------------------------------------------------------------- one evaluation

@dataclass(frozen=True)
class FixedDesign(Design):
    """A design with its block-diagonal composites computed once (the Monte Carlo builds thousands
    of loops from the same gains; ``Design.blk`` re-assembles them on every call)."""

    blocks: dict = dataclasses.field(default_factory=dict)

    def blk(self, matrix: str) -> np.ndarray:
        return self.blocks[matrix]


def fixed(design: Design) -> FixedDesign:
    from ..model.design import MATRICES
    return FixedDesign(design.name, design.areas, {m: design.blk(m) for m in MATRICES})


@dataclass(frozen=True)
class Setup:
    """Everything a Monte Carlo task needs (picklable): the nominal system, the designs, C_x, C_e,
    the first step, the absolute settling bands (per area, Hz), the seed."""

    system: System
    space: Space
    designs: tuple[Design, ...]
    Cx: np.ndarray
    Ce: np.ndarray
    window: StepWindow
    bands: np.ndarray
    seed: int
    n_hinf: int


def evaluate(plant: Plant, design: Design, setup: Setup, with_hinf: bool,
             basis: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """stable, max_re, hinf, peak_df, settling, exact of one design on one plant
    (``basis`` = (Wz, V) of the plant, shared by its designs)."""
    M, Bd, _ = closedloop.implemented(plant, design)
    Wz, V = plant_basis(plant) if basis is None else basis
    Ar, Br, V = reduced(M, Bd, Wz, V)
    lam, T = np.linalg.eig(Ar)
    max_re = float(lam.real.max())
    out = {"stable": max_re < 0.0, "max_re": max_re, "hinf": float("inf") if with_hinf else float("nan"),
           "peak_df": float("inf"), "settling": float("inf"), "exact": False}
    if not out["stable"]:
        return out
    Cdf, Cz = output_maps(plant, design, setup.Cx, setup.Ce)
    y, exact = step_response(Ar, Br @ setup.window.d, Cdf @ V, setup.window, (lam, T))
    tau = np.arange(setup.window.n_samples) * setup.window.dt
    peaks = np.abs(y).max(axis=0)
    settle = [settling_time(tau, y[:, i], limit=setup.bands[i]) for i in range(y.shape[1])]
    out.update(peak_df=float(peaks.max()), exact=exact,
               settling=float("nan") if np.any(np.isnan(settle)) else float(max(settle)))
    if with_hinf:
        red = hinf.remove_conserved(M, Bd, Cz, Wz)
        out["hinf"] = hinf.hinf_norm(red.A, red.B, red.C)[0]
    return out


def mc_chunk(task: tuple[Setup, int, int]) -> list[dict]:
    """Draws [start, stop) of the Monte Carlo, every design: one row per (draw, design)."""
    setup, start, stop = task
    rows = []
    for k in range(start, stop):
        f = draw_factors(setup.seed, k, setup.space)
        plant = build_plant(perturbed_system(setup.system, setup.space, f))
        basis = plant_basis(plant)
        for d in setup.designs:
            rows.append({"draw": k, "design": d.name, **evaluate(plant, d, setup, k < setup.n_hinf, basis)})
    return rows


def monte_carlo(setup: Setup, n_draws: int = N_DRAWS, chunk: int = CHUNK) -> pd.DataFrame:
    """Rows per (draw, design), in draw order, whatever the chunking or the executor."""
    tasks = [(setup, a, min(a + chunk, n_draws)) for a in range(0, n_draws, chunk)]
    rows = [r for part in map_tasks(mc_chunk, tasks, desc="robustness Monte Carlo") for r in part]
    return pd.DataFrame(rows)


def draws_frame(setup: Setup, n_draws: int) -> pd.DataFrame:
    """The factors of every draw (one column per parameter)."""
    F = np.array([draw_factors(setup.seed, k, setup.space) for k in range(n_draws)])
    return pd.DataFrame(F, columns=list(setup.space.names)).assign(draw=np.arange(n_draws))


# --------------------------------------------------------------------------- deterministic margin

def plant_basis(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """(Wz, V) of a plant: the conserved direction of its (x, z) loops and its complement."""
    Wz = conserved_basis(plant)
    return Wz, sla.null_space(Wz.T)


def stable_plant(plant: Plant, design: Design, basis: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """The implemented loop of ``design`` on ``plant``, less the conserved mode, is Hurwitz."""
    M, Bd, _ = closedloop.implemented(plant, design)
    Wz, V = plant_basis(plant) if basis is None else basis
    Ar, _, _ = reduced(M, Bd, Wz, V)
    return bool(np.linalg.eigvals(Ar).real.max() < 0.0)


def first_failure(ok, grid: np.ndarray, tol: float = BISECT_TOL, start: float = 0.0) -> tuple[float, bool]:
    """Largest s with ok(s') for every grid point s' <= s, refined by bisection in the first failing
    grid interval; (s, capped): capped when every grid point passes (s = grid[-1])."""
    prev = start
    for s in grid:
        if not ok(s):
            lo, hi = prev, float(s)
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if ok(mid) else (lo, mid)
            return lo, False
        prev = float(s)
    return float(grid[-1]), True


def margin_grid() -> np.ndarray:
    return np.round(np.arange(MARGIN_STEP, S_CAP + 1e-12, MARGIN_STEP), 12)


def margin_direction(task: tuple[System, Space, tuple[Design, ...], np.ndarray]) -> dict:
    """Along one fixed direction v (factors 1 + s r v): per design, the first unstable s (scan of
    ``margin_grid``, then bisection), and stability at s = 1 (the vertex of the Monte Carlo box)."""
    system, space, designs, v = task
    cache: dict[float, tuple] = {}

    def stable(s, d):
        if s not in cache:
            plant = build_plant(perturbed_system(system, space, 1.0 + s * space.half_width * v))
            cache[s] = (plant, plant_basis(plant))
        return stable_plant(cache[s][0], d, cache[s][1])

    out = {}
    for d in designs:
        s, capped = first_failure(lambda x, d=d: stable(x, d), margin_grid())
        out[d.name] = {"s": s, "capped": capped, "vertex_stable": stable(1.0, d)}
    return out


def margins(system: System, space: Space, designs, dirs: np.ndarray) -> list[dict]:
    """Per design: margin_s = min over the directions of the first unstable s (the largest s at
    which every direction is stable on [0, s]), capped flag, the binding direction, and the
    fraction of the directions' vertices (s = 1) that are stable. margin_direction is 1-based, like
    every index of the artifacts; 0 = none (every direction stable up to the cap)."""
    per = map_tasks(margin_direction, [(system, space, tuple(designs), v) for v in dirs],
                    desc="robustness margins")
    rows = []
    for d in designs:
        s = np.array([p[d.name]["s"] for p in per])
        k = int(np.argmin(s))
        rows.append({"design": d.name, "margin_s": float(s[k]),
                     "margin_capped": bool(all(p[d.name]["capped"] for p in per)),
                     "margin_direction": k + 1 if not per[k][d.name]["capped"] else 0,
                     "vertex_fraction_stable": float(np.mean([p[d.name]["vertex_stable"] for p in per]))})
    return rows


# --------------------------------------------------------------------------- the paper's promise

def composite_scaled(plant: Plant, design: Design, s: float) -> np.ndarray:
    """Eq. (14)'s system matrix with Delta A -> s Delta A where it enters (x' and e')."""
    n = plant.A.shape[0]
    K, H, L1 = design.blk("K"), design.blk("H"), design.blk("L1")
    Psi = np.eye(n) - H @ plant.C
    BK = plant.B @ K
    return np.block([[plant.A - BK + s * plant.dA, BK], [Psi @ (s * plant.dA), Psi @ plant.A - L1 @ plant.C]])


def max_re_less_conserved(M: np.ndarray, W: np.ndarray) -> float:
    """max Re of M's eigenvalues other than the conserved mode (flagged by ``eigen.conserved_mask``:
    only when W^T M = 0, so at s != 1 every eigenvalue counts)."""
    vals, flag = eigen.conserved_mask(M, W)
    return float(vals[~flag].real.max())


#: The sentence of the paper the promise rows test (Section 3.3, first sentence).
PAPER_QUOTE = ("Theorems 1 and 2 based on H-inf optimization can ensure that the composite closed-loop system (14) "
               "is robustly asymptotically stable")
PROMISE_COLUMNS = ["design", "scope", "check", "reading", "value", "comparison", "limit", "passed", "note"]


def promise_rows(case: Case, designs: list[Design]) -> pd.DataFrame:
    """One row per design and check (module docstring, part 1), the same readings for every design.

    scope ``paper``: Eq. (14) nominal and with Delta A scaled (the theorems' uncertainty);
    scope ``beyond``: the implemented loop and the physical tie-line scaling.
    """
    plant = build_plant(case.system)
    W2 = conserved_basis(plant)
    rows = []
    for d in designs:
        def add(scope, check, reading, value, comparison, limit, passed, note=""):
            rows.append((d.name, scope, check, reading, float(value), comparison, float(limit), bool(passed), note))

        Acl, _, _ = closedloop.composite(plant, d)
        m14 = max_re_less_conserved(Acl, W2)
        add("paper", "composite_eq14_max_re", "global Eq. (14), nominal Delta A, less the conserved tie-line mode",
            m14, "value < limit", 0.0, m14 < 0)
        M, _, _ = closedloop.implemented(plant, d)
        mi = max_re_less_conserved(M, W2)
        add("beyond", "implemented_max_re", "plant (1) + observers (3) + u = -K xhat as built, less the conserved mode",
            mi, "value < limit", 0.0, mi < 0)

        def ok_da(s, d=d):
            return max_re_less_conserved(composite_scaled(plant, d, s), W2) < 0

        grid = np.round(np.arange(0.0, DA_CAP + 1e-12, S_STEP), 12)
        s_da, capped = first_failure(ok_da, grid)
        add("paper", "deltaA_scale_s_max", "Eq. (14) with Delta A -> s Delta A (A fixed): largest s* with every s in "
            "[0, s*] stable (at s = 1 less the conserved mode, elsewhere every eigenvalue)",
            s_da, "value > limit (stable beyond the nominal interactions)", 1.0 + BISECT_TOL, s_da > 1.0 + BISECT_TOL,
            f"scan step {S_STEP:g} on [0, {DA_CAP:g}] + bisection to {BISECT_TOL:g}; capped: {capped}")
        add("paper", "deltaA_scale_interval_0_1", "Eq. (14) stable for every s in [0, 1] (interactions between none "
            "and nominal)", s_da, "value >= limit", 1.0 - BISECT_TOL, s_da >= 1.0 - BISECT_TOL)
        for s in (0.0, 0.5, 0.99, 1.01, 1.5):
            v = max_re_less_conserved(composite_scaled(plant, d, s), W2)
            add("paper", f"deltaA_scale_max_re_at_{s:g}", f"max Re of Eq. (14) with {s:g} Delta A (every eigenvalue "
                "counts at s != 1: the tie-line sum is not conserved there)", v, "value < limit", 0.0, v < 0)

        def ok_tie(s, d=d):
            return stable_plant(build_plant(scaled_system(case.system, s)), d)

        up = np.geomspace(2 ** 0.125, TIE_HI, 32)
        down = np.geomspace(2 ** -0.125, TIE_LO, 32)
        s_hi, cap_hi = _edge(ok_tie, up)
        s_lo, cap_lo = _edge(ok_tie, down)
        add("beyond", "tie_scale_s_hi", "T_ij -> s T_ij in A and Delta A (tie-line sum conserved, removed), gains "
            "fixed: stable on [1, s]", s_hi, "value > limit", 1.0, s_hi > 1.0,
            f"log grid to {TIE_HI:g} + bisection; capped: {cap_hi}")
        add("beyond", "tie_scale_s_lo", "as tie_scale_s_hi: stable on [s, 1]", s_lo, "value < limit", 1.0, s_lo < 1.0,
            f"log grid to {TIE_LO:g} + bisection; capped: {cap_lo}")
    return pd.DataFrame(rows, columns=PROMISE_COLUMNS)


def _edge(ok, grid: np.ndarray) -> tuple[float, bool]:
    """Last s of a monotone grid leaving 1 with ok at every point up to it, bisected (geometrically)
    inside the first failing interval; (s, capped)."""
    prev = 1.0
    for s in grid:
        if not ok(s):
            lo, hi = prev, float(s)
            while abs(np.log(hi / lo)) > BISECT_TOL:
                mid = (lo * hi) ** 0.5
                lo, hi = (mid, hi) if ok(mid) else (lo, mid)
            return lo, False
        prev = float(s)
    return float(grid[-1]), True


# --------------------------------------------------------------------------- summary and stage

def quantile(x: np.ndarray, q: float) -> float:
    """Quantile without interpolation (inf counts as the largest value)."""
    x = np.asarray(x, dtype=float)
    x = np.where(np.isnan(x), np.inf, x)
    return float(np.quantile(x, q, method="inverted_cdf"))


def summary(case: Case, setup: Setup, mc: pd.DataFrame, nominal: dict, margin_rows: list[dict]) -> pd.DataFrame:
    rows = []
    mrg = {m["design"]: m for m in margin_rows}
    for d in setup.designs:
        sub = mc[mc["design"] == d.name]
        hsub = sub[sub["draw"] < setup.n_hinf]
        row = {"case": case.name, "design": d.name, "n_draws": len(sub), "seed": setup.seed,
               "fraction_stable": float(sub["stable"].mean()), "n_unstable": int((~sub["stable"]).sum()),
               "max_re_p95": quantile(sub["max_re"], 0.95), "max_re_max": float(sub["max_re"].max())}
        row["hinf_nominal"] = nominal[d.name]["hinf"]
        row["n_hinf"] = len(hsub)
        for q in QUANTILES:
            row[f"hinf_p{round(100 * q):02d}"] = quantile(hsub["hinf"], q)
        row["peak_df_nominal"] = nominal[d.name]["peak_df"]
        for q in QUANTILES:
            row[f"peak_df_p{round(100 * q):02d}"] = quantile(sub["peak_df"], q)
        row["settling_nominal"] = nominal[d.name]["settling"]
        row["fraction_settled"] = float(np.isfinite(sub["settling"]).mean())
        for q in QUANTILES:
            row[f"settling_p{round(100 * q):02d}"] = quantile(sub["settling"], q)
        row["n_exact_fallback"] = int(sub["exact"].sum())
        row.update({k: mrg[d.name][k] for k in ("margin_s", "margin_capped", "margin_direction",
                                                "vertex_fraction_stable")})
        cx, ce = case_choices(case.synthesis)
        row.update({"n_directions": N_DIRECTIONS, "Cx": choice_label(cx), "Ce": choice_label(ce),
                    "step_time": setup.window.time, "window_s": setup.window.n_samples * setup.window.dt,
                    "band_rule": f"{BAND:g} x printed gains' nominal peak |df_i| (area i, first step)"})
        rows.append(row)
    return pd.DataFrame(rows)


def make_setup(case: Case, designs: list[Design], seed: int = SEED, n_hinf: int = N_HINF) -> Setup:
    """The Monte Carlo's fixed data; the bands come from the printed gains' nominal response
    (the design named ``published``; the first design if there is none, stated in the docstring)."""
    plant = build_plant(case.system)
    Cx, Ce = (output_matrix(c, plant.n_areas) for c in case_choices(case.synthesis))
    win = first_step(case)
    ref = next((d for d in designs if d.name == "published"), designs[0])
    probe = Setup(case.system, parameter_space(case.system), tuple(fixed(d) for d in designs), Cx, Ce, win,
                  np.zeros(plant.n_areas), seed, n_hinf)
    M, Bd, _ = closedloop.implemented(plant, ref)
    Ar, Br, V = reduced(M, Bd, conserved_basis(plant))
    Cdf, _ = output_maps(plant, ref, Cx, Ce)
    y, _ = step_response(Ar, Br @ win.d, Cdf @ V, win)
    return dataclasses.replace(probe, bands=BAND * np.abs(y).max(axis=0))


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``outdir/gains.csv`` -> robustness.csv, robustness_draws.csv, robustness_promise.csv,
    figures/robustness.{png,svg}."""
    from ..infra.artifacts import write_csv
    from . import plots

    outdir = Path(outdir)
    gains = pd.read_csv(outdir / "gains.csv")
    designs = [from_frame(gains, n) for n in ordered_designs(gains["design"])]
    setup = make_setup(case, designs)
    plant = build_plant(case.system)
    nominal = {d.name: evaluate(plant, d, setup, True) for d in designs}
    mc = monte_carlo(setup)
    dirs = directions(setup.seed, setup.space)
    table = summary(case, setup, mc, nominal, margins(case.system, setup.space, setup.designs, dirs))
    wide = draws_frame(setup, N_DRAWS)
    for d in designs:
        sub = mc[mc["design"] == d.name].set_index("draw")
        for col in ("stable", "max_re", "hinf", "peak_df", "settling"):
            wide[f"{d.name}_{col}"] = sub[col].reindex(wide["draw"]).to_numpy()
    wide = wide[["draw", *[c for c in wide.columns if c != "draw"]]]
    wide["draw"] += 1          # 1-based in the artifact, like every index; draw k used spawn key k - 1
    written = [write_csv(outdir / ROBUSTNESS_NAME, table), write_csv(outdir / DRAWS_NAME, wide),
               write_csv(outdir / PROMISE_NAME, promise_rows(case, designs))]
    written += plots.robustness_figure(case, mc, table, outdir / "figures" / FIGURE_STEM)
    return written
