"""Time-response and control-effort metrics of the archived responses:
``artifacts/<case>/metrics.csv`` (Section 4's "damped to zero with less time,
less and smaller oscillations", "better LFC performance", with the effort
that buys them beside them).

A tidy (long) table: one value per row, with its unit. Columns ``design,
area, signal, step, step_time, window_end, metric, value, unit``; ``area`` and
``step`` are one-based, as in the paper. Per design, area and load step, over
the window from that step to the next one (or to the horizon):

* responses ``df`` (Hz), ``dPtie`` and ``ACE`` (pu), y being a deviation from
  nominal:

  - ``peak``: max |y| over the window; ``t_peak``: its time after the step (s);
  - ``band``: half-width of the settling band (signal units), the SAME for
    every design: ``BAND`` (2 %) of the reference peak of that area, signal
    and step. The reference is the printed gains' response (design
    ``published``); without it, the largest peak over the designs. A band of
    2 % of each design's own peak (the rule before) is a different yardstick
    per design and penalises the design with the smaller peak;
  - ``settling_time``: time after the step of the last exit from the band
    (interpolated between the two samples around it), NaN when the window's
    last sample is still outside; ``settled`` 1 or 0;
  - ``itae`` = int (t - t_step) |y| dt (unit x s^2), ``ise`` = int y^2 dt
    (unit^2 x s), trapezoid rule on the grid;
  - ``zero_crossings``: sign changes of y, ignoring samples within a noise
    floor of ``NOISE_FLOOR`` (1e-3) of the reference peak (the same for every
    design, like the band), so rounding-level wiggles are not oscillations;
  - ``end_value``: y at the window's last sample;

* control effort ``u`` (pu, the governor input u_i = -K_i xhat_i, Eq. (11)):

  - ``peak``: max |u| (pu); ``peak_rate``: max |du/dt| (pu/s), from forward
    differences on the grid (u is continuous; du/dt jumps at a load step, so
    central differences across the step would average the two sides). A
    transient faster than the archive's dt is averaged over one step, so
    ``peak_rate`` is a lower bound on the true peak rate, tighter on a finer
    grid (Case 1 is archived at dt = 0.05 s, Case 2 at 0.01 s; the fastest
    closed-loop modes are at Re ~ -40 1/s): compare it between designs of one
    case, not between cases;
  - ``integral_u2`` = int u^2 dt (pu^2 s), trapezoid rule. In steady state
    u_i covers area i's own load (u_i -> dP_Li), so this integral carries a
    share every design must pay; the transient part shows in the peaks;

* the load ``d`` (pu): ``increment``, the step of this area's load at this
  event (0 when the event does not touch the area), so the table says which
  load steps it measured (C12 of the claims checks that both cases share the
  first one).

y_f = 0 for df, dPtie and ACE: with the integral of ACE_i in every area a
stable loop ends at ACE_i = 0 for all i, hence equal frequencies, hence (sum_i
dPtie_i = 0 being conserved, Eq. (1)) df = 0 and dPtie_i = 0. It is the target,
not read from the window's last sample, so a response still moving at the end
of its window is reported as not settled rather than settled on a wrong value.

Readers that want one row per (design, area, signal, step) use :func:`wide`.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..paper.cases import Case

BAND = 0.02
NOISE_FLOOR = 1e-3
SIGNALS = ("df", "dPtie", "ACE")
UNITS = {"df": "Hz", "dPtie": "pu", "ACE": "pu", "u": "pu", "d": "pu"}
METRICS_NAME = "metrics.csv"
REFERENCE_DESIGN = "published"
COLUMNS = ["design", "area", "signal", "step", "step_time", "window_end", "metric", "value", "unit"]
KEYS = ["design", "area", "signal", "step", "step_time", "window_end"]


def metric_unit(signal: str, metric: str) -> str:
    """Unit of one metric of one signal.

    Parameters
    ----------
    signal : str
        A key of ``UNITS``: df (Hz), dPtie, ACE, u, d (pu).
    metric : str
        A metric name (peak, t_peak, band, settling_time, settled, itae, ise, zero_crossings,
        end_value, peak_rate, integral_u2, increment).

    Returns
    -------
    str
        The unit, e.g. "Hz", "s", "pu s^2", "pu^2 s", "pu/s", "1", "count".
    """
    u = UNITS[signal]
    return {"peak": u, "t_peak": "s", "band": u, "settling_time": "s", "settled": "1", "itae": f"{u} s^2",
            "ise": f"{u}^2 s", "zero_crossings": "count", "end_value": u, "peak_rate": f"{u}/s",
            "integral_u2": f"{u}^2 s", "increment": u}[metric]


# --------------------------------------------------------------------------- pure metric functions

def peak(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(max |y|, time of the first sample attaining it).

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    y : numpy.ndarray
        (K,) samples (signal units).

    Returns
    -------
    peak : float
        max |y| (signal units).
    t_peak : float
        Its time (s, on the scale of ``t``).
    """
    k = int(np.argmax(np.abs(y)))
    return float(abs(y[k])), float(t[k])


def settling_time(t: np.ndarray, y: np.ndarray, final: float = 0.0, band: float = BAND,
                  limit: float | None = None) -> float:
    """Time after which |y - final| stays <= limit; NaN if the last sample is outside.

    ``limit`` is the band's absolute half-width; without it, ``band`` times
    max|y - final| (the window's own peak). The exit from the band is located
    by linear interpolation between the last sample outside and the first one
    inside, so the result is not quantised to the grid (error O(dt^2)).

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    y : numpy.ndarray
        (K,) samples (signal units).
    final : float, optional
        Target value (signal units; default 0).
    band : float, optional
        Relative half-width when ``limit`` is None (default ``BAND``, 2 %).
    limit : float, optional
        Absolute half-width of the band (signal units).

    Returns
    -------
    float
        Settling time on the scale of ``t`` (s); t[0] when never outside; NaN when the last
        sample is outside.
    """
    dev = np.abs(y - final)
    limit = band * dev.max() if limit is None else float(limit)
    outside = np.nonzero(dev > limit)[0]
    if outside.size == 0:
        return float(t[0])
    k = outside[-1]
    if k == len(t) - 1:
        return float("nan")
    frac = (dev[k] - limit) / (dev[k] - dev[k + 1])
    return float(t[k] + frac * (t[k + 1] - t[k]))


def itae(t: np.ndarray, y: np.ndarray, final: float = 0.0, t0: float | None = None) -> float:
    """int (t - t0) |y - final| dt, trapezoid rule (t0 defaults to t[0]).

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    y : numpy.ndarray
        (K,) samples (signal units).
    final : float, optional
        Target value.
    t0 : float, optional
        Time origin of the weight (s).

    Returns
    -------
    float
        ITAE (signal units x s^2).
    """
    t0 = t[0] if t0 is None else t0
    return float(np.trapezoid((t - t0) * np.abs(y - final), t))


def ise(t: np.ndarray, y: np.ndarray, final: float = 0.0) -> float:
    """int (y - final)^2 dt, trapezoid rule.

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    y : numpy.ndarray
        (K,) samples (signal units).
    final : float, optional
        Target value.

    Returns
    -------
    float
        ISE (signal units^2 x s).
    """
    return float(np.trapezoid((y - final) ** 2, t))


def zero_crossings(y: np.ndarray, final: float = 0.0, floor: float = NOISE_FLOOR,
                   scale: float | None = None) -> int:
    """Sign changes of y - final, skipping samples with |y - final| <= floor * scale.

    ``scale`` defaults to max|y - final| (the window's own peak).

    Parameters
    ----------
    y : numpy.ndarray
        (K,) samples (signal units).
    final : float, optional
        Target value.
    floor : float, optional
        Noise floor relative to ``scale`` (default ``NOISE_FLOOR``).
    scale : float, optional
        Reference peak (signal units).

    Returns
    -------
    int
        Number of sign changes (0 for an all-zero window).
    """
    dev = y - final
    scale = float(np.abs(dev).max()) if scale is None else float(scale)
    if scale == 0.0:
        return 0
    s = np.sign(dev[np.abs(dev) > floor * scale])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def peak_rate(t: np.ndarray, u: np.ndarray) -> float:
    """max |du/dt| from forward differences (units of u per s); 0 for fewer than two samples.

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    u : numpy.ndarray
        (K,) samples (pu for the control input).

    Returns
    -------
    float
        pu/s for u.
    """
    if len(t) < 2:
        return 0.0
    return float(np.max(np.abs(np.diff(u) / np.diff(t))))


def integral_square(t: np.ndarray, u: np.ndarray) -> float:
    """int u^2 dt, trapezoid rule.

    Parameters
    ----------
    t : numpy.ndarray
        (K,) times (s).
    u : numpy.ndarray
        (K,) samples (pu).

    Returns
    -------
    float
        pu^2 s for u.
    """
    return float(np.trapezoid(u ** 2, t))


def response_metrics(tau: np.ndarray, y: np.ndarray, reference_peak: float) -> dict[str, float]:
    """Metrics of one response window (tau = time since the step), against the shared reference peak.

    Parameters
    ----------
    tau : numpy.ndarray
        (K,) time since the step (s).
    y : numpy.ndarray
        (K,) response: df (Hz), dPtie or ACE (pu).
    reference_peak : float
        The shared reference peak of this area, signal and step (signal units).

    Returns
    -------
    dict of str to float
        peak, t_peak, band, settled, settling_time, itae, ise, zero_crossings, end_value
        (units: ``metric_unit``).
    """
    p, tp = peak(tau, y)
    band = BAND * reference_peak
    ts = settling_time(tau, y, 0.0, limit=band)
    return {"peak": p, "t_peak": tp, "band": band, "settled": float(np.isfinite(ts)), "settling_time": ts,
            "itae": itae(tau, y, 0.0, t0=0.0), "ise": ise(tau, y, 0.0),
            "zero_crossings": float(zero_crossings(y, 0.0, scale=reference_peak)), "end_value": float(y[-1])}


def effort_metrics(tau: np.ndarray, u: np.ndarray) -> dict[str, float]:
    """Control-effort metrics of one window.

    Parameters
    ----------
    tau : numpy.ndarray
        (K,) time since the step (s).
    u : numpy.ndarray
        (K,) control input u_i (pu).

    Returns
    -------
    dict of str to float
        {"peak": pu, "peak_rate": pu/s, "integral_u2": pu^2 s}.
    """
    return {"peak": float(np.max(np.abs(u))), "peak_rate": peak_rate(tau, u), "integral_u2": integral_square(tau, u)}


def reference_peaks(peaks: dict[tuple, float], designs: list[str]) -> dict[tuple, float]:
    """{(area, signal, step): reference peak}: the printed gains' peak, else the largest over designs.

    ``peaks`` maps (design, area, signal, step) to that window's peak.

    Parameters
    ----------
    peaks : dict of tuple to float
        {(design, area, signal, step): peak} (signal units).
    designs : list of str
        The designs present.

    Returns
    -------
    dict of tuple to float
        {(area, signal, step): reference peak}.
    """
    out: dict[tuple, float] = {}
    for (d, *cell), p in peaks.items():
        cell = tuple(cell)
        if REFERENCE_DESIGN in designs:
            if d == REFERENCE_DESIGN:
                out[cell] = p
        else:
            out[cell] = max(out.get(cell, 0.0), p)
    return out


# --------------------------------------------------------------------------- windows and tables

def step_windows(case: Case) -> list[tuple[float, float, dict[int, float]]]:
    """(start, end, {zero-based area: increment pu}) per load step; simultaneous events are one step.

    Parameters
    ----------
    case : Case
        The case (load events, horizon in s).

    Returns
    -------
    list of tuple
        (start s, end s, {area: increment pu}), in time order; the last window ends at the horizon.
    """
    times = sorted({d.time for d in case.disturbances})
    out = []
    for j, t0 in enumerate(times):
        t1 = times[j + 1] if j + 1 < len(times) else case.horizon
        inc: dict[int, float] = {}
        for d in case.disturbances:
            if d.time == t0:
                inc[d.area] = inc.get(d.area, 0.0) + d.step
        out.append((t0, t1, inc))
    return out


def window_mask(t: np.ndarray, start: float, end: float, last: bool) -> np.ndarray:
    """[start, end) on the grid, closed at the horizon for the last window.

    Parameters
    ----------
    t : numpy.ndarray
        (K,) grid (s).
    start, end : float
        Window edges (s), matched to a relative 1e-9.
    last : bool
        Close the window at ``end``.

    Returns
    -------
    numpy.ndarray
        (K,) bool mask.
    """
    eps = 1e-9 * max(1.0, abs(end))
    return (t >= start - eps) & ((t <= end + eps) if last else (t < end - eps))


def frames_metrics(case: Case, frames: dict[tuple[str, int], pd.DataFrame]) -> pd.DataFrame:
    """metrics.csv from {(design, one-based area): archived frame (t, fields)}.

    Parameters
    ----------
    case : Case
        The case (load steps, horizon).
    frames : dict of tuple to pandas.DataFrame
        {(design, one-based area): frame with t (s), df, dPtie, ACE, u, ... (``Trajectory.area_frame``)}.

    Returns
    -------
    pandas.DataFrame
        The long table, columns ``COLUMNS``.
    """
    wins = step_windows(case)
    designs = list(dict.fromkeys(d for d, _ in frames))
    cut = {}
    for (d, a), f in frames.items():
        t = f["t"].to_numpy()
        for j, (t0, t1, _) in enumerate(wins):
            m = window_mask(t, t0, t1, j == len(wins) - 1)
            cut[(d, a, j)] = (t[m] - t0, f.loc[m])
    peaks = {(d, a, sig, j): float(np.abs(w[sig].to_numpy()).max()) if len(w) else 0.0
             for (d, a, j), (_, w) in cut.items() for sig in SIGNALS}
    ref = reference_peaks(peaks, designs)
    rows = []
    for (d, a), _ in frames.items():
        for j, (t0, t1, inc) in enumerate(wins):
            tau, w = cut[(d, a, j)]
            key = (d, a, None, j + 1, t0, t1)
            vals: list[tuple[str, str, float]] = []
            if len(tau):
                for sig in SIGNALS:
                    vals += [(sig, k, v) for k, v in
                             response_metrics(tau, w[sig].to_numpy(), ref[(a, sig, j)]).items()]
                vals += [("u", k, v) for k, v in effort_metrics(tau, w["u"].to_numpy()).items()]
            vals.append(("d", "increment", float(inc.get(a - 1, 0.0))))
            rows += [(key[0], key[1], sig, key[3], key[4], key[5], k, v, metric_unit(sig, k)) for sig, k, v in vals]
    return pd.DataFrame(rows, columns=COLUMNS)


def archive_metrics(case: Case, archive_path: Path) -> pd.DataFrame:
    """``frames_metrics`` of every design and area of an archive.

    Parameters
    ----------
    case : Case
        The case.
    archive_path : pathlib.Path
        The MCAP archive (timeseries.mcap), logical topics /<design>/area<i> (i from 1).

    Returns
    -------
    pandas.DataFrame
        The long table, columns ``COLUMNS``.
    """
    from . import archive

    frames = archive.read_topics(archive_path)
    ordered = {}
    for name in archive.list_topics(archive_path):
        _, design, area = name.split("/")
        ordered[(design, int(area.removeprefix("area")))] = frames[name]
    return frames_metrics(case, ordered)


def wide(m: pd.DataFrame) -> pd.DataFrame:
    """One row per (design, area, signal, step), one column per metric (units in the long table).

    Parameters
    ----------
    m : pandas.DataFrame or None
        The long table (columns ``COLUMNS``).

    Returns
    -------
    pandas.DataFrame
        Columns ``KEYS`` and one per metric; empty (columns ``KEYS``) for an empty or None table.
    """
    if m is None or m.empty:
        return pd.DataFrame(columns=KEYS)
    # a malformed table with a repeated cell keeps its first value rather than failing every reader
    m = m.drop_duplicates(KEYS + ["metric"], keep="first")
    w = m.set_index(KEYS + ["metric"])["value"].unstack("metric").reset_index()
    w.columns.name = None
    return w


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``outdir/timeseries.mcap`` -> ``outdir/metrics.csv``.

    Parameters
    ----------
    case : Case
        The case.
    outdir : pathlib.Path
        The case's output folder.

    Returns
    -------
    list of pathlib.Path
        The metrics.csv written.
    """
    from .archive import ARCHIVE_NAME
    from ..infra.artifacts import write_csv

    outdir = Path(outdir)
    return [write_csv(outdir / METRICS_NAME, archive_metrics(case, outdir / ARCHIVE_NAME))]
