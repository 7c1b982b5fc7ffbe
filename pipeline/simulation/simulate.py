"""Exact simulation of the implemented closed loop under the load steps of Section 4.

The loop is the plant of Eq. (1)-(2) with its area interactions Delta A, the
N decentralised observers of Eq. (3)-(4) and the controllers u = -K xhat of
Eq. (11)-(12), in (x, z) coordinates (``closedloop.implemented``):

    s = (x, z),   s' = M s + B_d d(t),   s(0) = 0,

with d(t) (pu) piecewise constant: each load event of the case file adds its
step to d_i at its time and the sum is held afterwards (right-continuous, so
d at an event instant is the new value).

Between events the solution is exact: s(t0 + tau) = Phi(tau) s(t0) +
Gamma(tau) d, where [[Phi, Gamma], [0, I]] = expm([[M, B_d], [0, 0]] tau)
(the block-exponential trick, no inversion of M, which is singular because
sum_i dPtie_i is conserved). On the uniform grid t_k = k dt one (Phi, Gamma)
pair for dt serves every step; a step that contains an event strictly inside
it is split at the event with two extra exponentials, so off-grid events are
exact too. The samples are therefore exact up to floating-point rounding at
any dt: dt only sets how finely the curves and the metrics (peak time,
integrals) are resolved. 10 ms is plenty for that: the fastest closed-loop
mode of either case is |lambda| ~ 40 1/s (observer strip a = -40), i.e. a
time constant of 25 ms, and those modes are hardly excited by d (the
observers decouple it, Psi F = 0, Eq. (9)); the responses the paper plots
evolve on 0.1-100 s scales.

Time in s, df in Hz, powers in pu, int ACE in pu s (``model.STATE_NAMES``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.linalg as sla

from ..paper.cases import Case, Disturbance
from ..model.closedloop import implemented
from ..model.design import Design
from ..model.plant import I_DF, I_DPTIE, N_STATES, STATE_NAMES, Plant

#: An event closer than this fraction of a step to a grid point is put on the
#: grid point: the state moved by the offset is ~1e-9 dt |B_d d| ~ 1e-13 pu,
#: far below anything plotted or measured, and it avoids a split with a
#: sub-rounding interval.
ON_GRID_FRACTION = 1e-9


@dataclass(frozen=True)
class Schedule:
    """Piecewise-constant load d(t): ``levels[j]`` (pu, one column per area)
    holds on [times[j], times[j+1]); d = 0 before ``times[0]``.

    Parameters
    ----------
    times : numpy.ndarray
        (J,) distinct event times, increasing (s).
    levels : numpy.ndarray
        (J, N) cumulative load deviation d after each event time (pu).
    """

    times: np.ndarray   # (J,) distinct event times, increasing (s)
    levels: np.ndarray  # (J, N) cumulative load deviation after each event time (pu)

    def at(self, t: np.ndarray) -> np.ndarray:
        """d(t) on an array of times (right-continuous).

        Parameters
        ----------
        t : numpy.ndarray
            (K,) times (s).

        Returns
        -------
        numpy.ndarray
            (K, N) load deviation d (pu).
        """
        idx = np.searchsorted(self.times, t, side="right") - 1
        out = np.zeros((len(t), self.levels.shape[1]))
        on = idx >= 0
        out[on] = self.levels[idx[on]]
        return out


def load_schedule(disturbances: tuple[Disturbance, ...], n_areas: int) -> Schedule:
    """Group simultaneous events (Case 2 steps all three areas at 45 s) and
    accumulate the increments: each event is a step *increment* of d_i.

    Parameters
    ----------
    disturbances : tuple of Disturbance
        The case's load events (time in s, zero-based area, step in pu).
    n_areas : int
        Number of areas N.

    Returns
    -------
    Schedule
        The piecewise-constant d(t).
    """
    times = sorted({d.time for d in disturbances})
    levels = np.zeros((len(times), n_areas))
    cur = np.zeros(n_areas)
    for j, t in enumerate(times):
        for d in disturbances:
            if d.time == t:
                cur[d.area] += d.step
        levels[j] = cur
    return Schedule(np.array(times, dtype=float), levels)


def step_maps(M: np.ndarray, Bd: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) = (e^{M tau}, int_0^tau e^{M s} ds B_d) from one block exponential.

    Parameters
    ----------
    M : numpy.ndarray
        (n x n) loop matrix (1/s).
    Bd : numpy.ndarray
        (n x q) input matrix of d.
    tau : float
        Interval (s).

    Returns
    -------
    Phi : numpy.ndarray
        (n x n) e^{M tau}.
    Gamma : numpy.ndarray
        (n x q) int_0^tau e^{M s} ds B_d (the map of a constant d over tau).
    """
    n, q = Bd.shape
    aug = np.zeros((n + q, n + q))
    aug[:n, :n] = M
    aug[:n, n:] = Bd
    E = sla.expm(aug * tau)
    return E[:n, :n], E[:n, n:]


#: Samples per block of the vectorised propagation (see ``exact_response``).
BLOCK = 128


def block_maps(M: np.ndarray, Bd: np.ndarray, dt: float, size: int = BLOCK) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_j, Gamma_j) = step_maps(M, B_d, j dt) for j = 1..size, stacked: (size, n, n), (size, n, q).

    By the semigroup property from the one-step maps (one exponential, not
    ``size``): Phi_j = Phi_1 Phi_{j-1}, Gamma_j = Gamma_{j-1} + Phi_{j-1} Gamma_1.

    Parameters
    ----------
    M : numpy.ndarray
        (n x n) loop matrix.
    Bd : numpy.ndarray
        (n x q) input matrix of d.
    dt : float
        Grid step (s).
    size : int, optional
        Number of maps (default ``BLOCK``).

    Returns
    -------
    P : numpy.ndarray
        (size, n, n) Phi_j.
    G : numpy.ndarray
        (size, n, q) Gamma_j.
    """
    Phi, Gam = step_maps(M, Bd, dt)
    P = np.empty((size, *Phi.shape))
    G = np.empty((size, *Gam.shape))
    P[0], G[0] = Phi, Gam
    for j in range(1, size):
        P[j] = Phi @ P[j - 1]
        G[j] = G[j - 1] + P[j - 1] @ Gam
    return P, G


def exact_response(M: np.ndarray, Bd: np.ndarray, dt: float, n_steps: int, schedule: Schedule,
                   s0: np.ndarray | None = None) -> np.ndarray:
    """Exact samples s(k dt), k = 0..n_steps, of s' = M s + B_d d(t).

    Within a run of steps with constant d and no event inside, the samples
    after a start sample s_a are s_{a+j} = Phi_j s_a + Gamma_j d with the
    maps for j dt (j = 1..BLOCK) computed once: one vectorised product per
    block of BLOCK samples instead of a Python-level loop per sample. A step with an event
    strictly inside it is split at the event(s) with their own exponentials.
    Returns an (n_steps + 1, n) array. Pure: arrays in, arrays out.

    Parameters
    ----------
    M : numpy.ndarray
        (n x n) loop matrix (``closedloop.implemented``'s A_xz).
    Bd : numpy.ndarray
        (n x q) input matrix of d (pu).
    dt : float
        Grid step (s).
    n_steps : int
        Number of steps; samples at k dt, k = 0..n_steps.
    schedule : Schedule
        The load d(t).
    s0 : numpy.ndarray, optional
        (n,) initial state; None: zero.

    Returns
    -------
    numpy.ndarray
        (n_steps + 1, n) samples s(k dt), in the units of the state (Hz, pu, pu s).
    """
    n, q = Bd.shape
    s = np.zeros(n) if s0 is None else np.array(s0, dtype=float)
    out = np.empty((n_steps + 1, n))
    out[0] = s
    # Event j as a position on the grid: either on grid point k (switch the
    # level at the start of step k) or strictly inside step k (split it).
    level_at_step = np.zeros((n_steps, q))
    inner: dict[int, list[tuple[float, np.ndarray]]] = {}
    bounds = {n_steps}
    for j, p in enumerate(schedule.times / dt):
        k = int(round(p))
        if abs(p - k) <= ON_GRID_FRACTION:
            if k < n_steps:
                level_at_step[k:] = schedule.levels[j]
                bounds.add(k)
        else:
            k = int(np.floor(p))
            if k < n_steps:
                inner.setdefault(k, []).append((schedule.times[j] - k * dt, schedule.levels[j]))
                level_at_step[k + 1:] = schedule.levels[j]
                bounds.update((k, k + 1))
    bounds = sorted(bounds)
    size = min(BLOCK, n_steps)
    P, G = block_maps(M, Bd, dt, size)
    k = 0
    while k < n_steps:
        if k in inner:
            # Exact split: level before the event(s) up to each event, then the new one.
            t_prev, lev = 0.0, level_at_step[k]
            for t_in, new in inner[k]:
                P1, G1 = step_maps(M, Bd, t_in - t_prev)
                s = P1 @ s + G1 @ lev
                t_prev, lev = t_in, new
            P1, G1 = step_maps(M, Bd, dt - t_prev)
            s = P1 @ s + G1 @ lev
            out[k + 1] = s
            k += 1
            continue
        end = next(b for b in bounds if b > k)
        drive = G @ level_at_step[k]              # (size, n): Gamma_j d for this run's level
        while k < end:
            m = min(size, end - k)
            out[k + 1:k + 1 + m] = P[:m] @ s + drive[:m]
            s = out[k + m]
            k += m
    return out


@dataclass(frozen=True)
class Trajectory:
    """Every recorded signal of one design on the grid t (s).

    K samples, n = 5 N states, N areas; states in Hz, pu, pu, pu, pu s per area.

    Parameters
    ----------
    design : str
        The design's name.
    t : numpy.ndarray
        (K,) times (s).
    x, z, xhat, e : numpy.ndarray
        (K, n) each: x the state of Eq. (1); z the observer's, Eq. (3); xhat = z + H y;
        e = x - xhat.
    u : numpy.ndarray
        (K, N) control input -K xhat (pu).
    d : numpy.ndarray
        (K, N) load deviation (pu).
    ace : numpy.ndarray
        (K, N) ACE_i = beta_i df_i + dPtie_i (pu).
    """

    design: str
    t: np.ndarray     # (K,)
    x: np.ndarray     # (K, n) plant state, Eq. (1)
    z: np.ndarray     # (K, n) observer state, Eq. (3)
    xhat: np.ndarray  # (K, n) estimate z + H y
    e: np.ndarray     # (K, n) estimation error x - xhat
    u: np.ndarray     # (K, N) control input -K xhat (pu)
    d: np.ndarray     # (K, N) load deviation (pu)
    ace: np.ndarray   # (K, N) ACE_i = beta_i df_i + dPtie_i (pu)

    @property
    def n_areas(self) -> int:
        """Number of areas N.

        Returns
        -------
        int
            Columns of ``u``.
        """
        return self.u.shape[1]

    def area_frame(self, i: int) -> pd.DataFrame:
        """Area i's signals (zero-based i) under the archive's field names.

        Parameters
        ----------
        i : int
            Zero-based area index.

        Returns
        -------
        pandas.DataFrame
            (K rows) columns t (s); df, dPm, dPv, dPtie, intACE (Hz, pu, pu, pu, pu s); ACE, u, d (pu);
            then each state with the suffix ``_hat`` and ``_err``.
        """
        sl = slice(N_STATES * i, N_STATES * (i + 1))
        cols = {"t": self.t}
        for k, name in enumerate(STATE_NAMES):
            cols[name] = self.x[:, sl][:, k]
        cols["ACE"] = self.ace[:, i]
        cols["u"] = self.u[:, i]
        cols["d"] = self.d[:, i]
        for k, name in enumerate(STATE_NAMES):
            cols[f"{name}_hat"] = self.xhat[:, sl][:, k]
        for k, name in enumerate(STATE_NAMES):
            cols[f"{name}_err"] = self.e[:, sl][:, k]
        return pd.DataFrame(cols)


def grid(case: Case) -> np.ndarray:
    """t_k = k dt, k = 0..horizon/dt (the case loader checks dt divides the horizon).

    Parameters
    ----------
    case : Case
        The case (horizon and dt in s).

    Returns
    -------
    numpy.ndarray
        (horizon/dt + 1,) times (s).
    """
    n_steps = int(round(case.horizon / case.dt))
    return np.arange(n_steps + 1) * case.dt


def outputs(plant: Plant, design: Design, design_name: str, t: np.ndarray, s: np.ndarray,
            schedule: Schedule) -> Trajectory:
    """Recorded signals from the (x, z) samples: xhat = z + H C x (Eq. (3)),
    u = -K xhat (Eq. (12)), e = x - xhat, ACE_i = beta_i df_i + dPtie_i (Eq. (1)).

    Parameters
    ----------
    plant : Plant
        The plant (n = 5 N states, C, beta in pu/Hz).
    design : Design
        The gains (K, H).
    design_name : str
        Name recorded in the Trajectory.
    t : numpy.ndarray
        (K,) times (s).
    s : numpy.ndarray
        (K, 2n) samples of (x, z).
    schedule : Schedule
        The load d(t) (pu).

    Returns
    -------
    Trajectory
    """
    n = plant.A.shape[0]
    x, z = s[:, :n], s[:, n:]
    HC = design.blk("H") @ plant.C
    xhat = z + x @ HC.T
    u = -xhat @ design.blk("K").T
    idx_f = np.arange(plant.n_areas) * N_STATES + I_DF
    idx_t = np.arange(plant.n_areas) * N_STATES + I_DPTIE
    ace = x[:, idx_f] * plant.beta + x[:, idx_t]
    return Trajectory(design=design_name, t=t, x=x, z=z, xhat=xhat, e=x - xhat, u=u,
                      d=schedule.at(t), ace=ace)


def simulate(plant: Plant, design: Design, case: Case) -> Trajectory:
    """Exact response of one design to the case's load steps from zero initial state.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    design : Design
        The gains, implemented as given (``closedloop.implemented``).
    case : Case
        Load steps, horizon and dt (s).

    Returns
    -------
    Trajectory
        On the case's grid; cut before a diverged sample (``diverged_at``).
    """
    M, Bd, _ = implemented(plant, design)
    schedule = load_schedule(case.disturbances, plant.n_areas)
    t = grid(case)
    with np.errstate(over="ignore", invalid="ignore"):     # an unstable loop may leave the float range
        s = exact_response(M, Bd, case.dt, len(t) - 1, schedule)
        n = diverged_at(s, np.abs(design.blk("K")).max() + np.abs(design.blk("H")).max() + 1.0)
        return outputs(plant, design, design.name, t[:n], s[:n], schedule)


#: A state beyond this (pu, Hz) is a diverged response, not a physical one; the recorded trajectory
#: ends before it. Why: an unstable design's exact response grows until it overflows to inf, which
#: the archive refuses; below this bound its squares (ISE) and its products with the gains stay finite.
DIVERGED = 1e100


def diverged_at(s: np.ndarray, gain: float = 1.0) -> int:
    """The number of leading samples of ``s`` whose states (and those times ``gain``, the largest
    gain entry: u and the estimates) stay finite and within ``DIVERGED``; ``len(s)`` for a bounded
    response. The trajectory of an unstable design is cut there (its eigenvalues say "unstable";
    the metrics of the steps it no longer reaches are left out).

    Parameters
    ----------
    s : numpy.ndarray
        (K, n) samples.
    gain : float, optional
        Largest gain entry (the bound is ``DIVERGED`` / max(1, gain)).

    Returns
    -------
    int
        Number of leading bounded samples (K when all are).
    """
    bound = DIVERGED / max(1.0, float(gain))
    bad = ~np.all(np.abs(s) <= bound, axis=1)        # NaN compares False: bad too
    return int(np.argmax(bad)) if bad.any() else len(s)


def simulate_ivp(plant: Plant, design: Design, case: Case, method: str = "RK45", rtol: float = 1e-12,
                 atol: float = 1e-16, t_end: float | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """Independent reference: ``scipy.integrate.solve_ivp`` on the same loop.

    Integrates piece by piece between event times (restarting at each jump of
    d, as any careful use of an adaptive integrator must) and evaluates the
    dense output on the case's grid. Returns (t, s, number of rhs evaluations).

    Default RK45 at rtol 1e-12: RK45 and LSODA at 1e-12 agree with the
    exact samples to ~1e-11 of a signal's peak. DOP853 is not the default
    because of its dense output, not its steps: over Case 1's 300 s at rtol
    1e-12 (atol 1e-16) its samples on the 10 ms grid, interpolated by its
    7th-order dense output, miss the exact solution by 6.7e-7 of a signal's
    peak, while its own steps (8th order, no interpolation) miss it by 3.6e-9
    (measured against the exact solution at the step instants,
    ``bench/bench_simulation.py``, ``exact_at``); at 1e-10, 1.5e-4 against
    9.5e-8. The loop matrix is strongly non-normal (||M||_2 ~ 7e4 for Case
    2's K_i ~ 2e3, eigenvalues |lambda| <= 40), which the interpolant's
    error, not controlled by the step-size selection, amplifies.

    Parameters
    ----------
    plant : Plant
        The case's plant.
    design : Design
        The gains.
    case : Case
        Load steps, horizon and dt (s).
    method : str, optional
        ``solve_ivp`` method (default "RK45").
    rtol, atol : float, optional
        ``solve_ivp`` tolerances.
    t_end : float, optional
        Stop at this time (s); None: the horizon.

    Returns
    -------
    t : numpy.ndarray
        (K,) grid times (s).
    s : numpy.ndarray
        (K, 2n) samples of (x, z).
    nfev : int
        Number of right-hand-side evaluations.

    Raises
    ------
    RuntimeError
        If ``solve_ivp`` fails on an interval.
    """
    from scipy.integrate import solve_ivp

    M, Bd, _ = implemented(plant, design)
    schedule = load_schedule(case.disturbances, plant.n_areas)
    t = grid(case)
    if t_end is not None:
        t = t[t <= t_end + 1e-12]
    edges = [0.0] + [float(x) for x in schedule.times if 0.0 < x < t[-1]] + [float(t[-1])]
    s = np.zeros(M.shape[0])
    out = np.empty((len(t), M.shape[0]))
    nfev = 0
    for a, b in zip(edges[:-1], edges[1:]):
        lev = schedule.at(np.array([a]))[0]
        c = Bd @ lev
        sel = (t >= a) & ((t < b) | (b == edges[-1]))
        # Implicit methods get the exact constant Jacobian; explicit ones take none.
        # (LSODA's wrapper only takes a callable Jacobian.)
        extra = {"jac": M} if method in ("Radau", "BDF") else {"jac": lambda _t, _y: M} if method == "LSODA" else {}
        sol = solve_ivp(lambda _t, y, c=c: M @ y + c, (a, b), s, method=method, rtol=rtol, atol=atol,
                        dense_output=True, **extra)
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed on [{a}, {b}]: {sol.message}")
        nfev += sol.nfev
        if sel.any():
            out[sel] = sol.sol(t[sel]).T
        s = sol.y[:, -1]
    return t, out, nfev


def relative_error(a: Trajectory, b: Trajectory) -> float:
    """Largest error of ``a`` against the reference ``b``, each recorded signal
    scaled by the peak of the physical quantity it is about: x_k and xhat_k by
    their own peak, e_k = x_k - xhat_k by the peak of x_k (an estimation error
    is judged against the signal being estimated; e_df is structurally ~1e-7
    and would turn rounding into a large 'relative' error), u by its peak.
    The internal observer state z enters through xhat = z + H y.

    Parameters
    ----------
    a : Trajectory
        The trajectory under test.
    b : Trajectory
        The reference, on the same grid.

    Returns
    -------
    float
        Largest scaled error (dimensionless).

    Raises
    ------
    ValueError
        If a reference signal is identically zero.
    """
    px = np.abs(b.x).max(axis=0)
    pairs = [(a.x, b.x, px), (a.xhat, b.xhat, np.abs(b.xhat).max(axis=0)), (a.e, b.e, px),
             (a.u, b.u, np.abs(b.u).max(axis=0))]
    worst = 0.0
    for sa, sb, scale in pairs:
        if not np.all(scale > 0):
            raise ValueError("a reference signal is identically zero: no relative scale")
        worst = max(worst, float((np.abs(sa - sb).max(axis=0) / scale).max()))
    return worst


def ivp_trajectory(plant: Plant, design: Design, case: Case, **kw) -> Trajectory:
    """``simulate_ivp`` turned into a Trajectory (same recorded signals).

    Parameters
    ----------
    plant, design, case
        As for ``simulate_ivp``.
    **kw
        ``simulate_ivp``'s keyword arguments.

    Returns
    -------
    Trajectory
        Named "<design>:ivp".
    """
    t, s, _ = simulate_ivp(plant, design, case, **kw)
    return outputs(plant, design, f"{design.name}:ivp", t, s, load_schedule(case.disturbances, plant.n_areas))


#: Order in which designs are simulated, archived and drawn; others follow sorted.
DESIGN_ORDER = ("published", "integrated", "separated")


def ordered_designs(names) -> list[str]:
    """Design names in ``DESIGN_ORDER``, then the others sorted; duplicates dropped.

    Parameters
    ----------
    names : iterable of str
        Design names.

    Returns
    -------
    list of str
    """
    names = list(dict.fromkeys(names))
    return [n for n in DESIGN_ORDER if n in names] + sorted(n for n in names if n not in DESIGN_ORDER)


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: simulate every design in ``outdir/gains.csv``; write ``outdir/timeseries.mcap``.

    Parameters
    ----------
    case : Case
        The case.
    outdir : pathlib.Path
        The case's output folder (holds gains.csv).

    Returns
    -------
    list of pathlib.Path
        The archive written.
    """
    from . import archive
    from ..model.design import from_frame
    from ..model.plant import build_plant

    outdir = Path(outdir)
    gains_path = outdir / "gains.csv"
    gains = pd.read_csv(gains_path)
    plant = build_plant(case.system)
    names = ordered_designs(gains["design"])
    trajectories = [simulate(plant, from_frame(gains, n), case) for n in names]
    return [archive.write_archive(outdir / archive.ARCHIVE_NAME, case, trajectories, gains_path)]
