"""Time-response metrics of the archived responses (Section 4's "damped to zero
with less time, less and smaller oscillations"): ``artifacts/<case>/metrics.csv``.

Per design, area, signal (df in Hz, dPtie and ACE in pu) and load step, over
the window from that step to the next one (or to the horizon):

* ``peak``: max |y| over the window (y is already a deviation from nominal),
  and ``t_peak``, its time after the step (s);
* ``settling_time``: 2 % settling time after the step (s). Band: |y - y_f| <=
  0.02 * max_window |y - y_f|, with y_f the final value. For a classical
  step from y0 to y_f this is 2 % of the step size |y_f - y0| (the response
  is farthest from y_f at the start); for the LFC signals, which go out and
  come back (y_f = 0, see below), it is 2 % of the peak deviation. It is the
  time of the last exit from the band (interpolated between the two samples
  around it), NaN (``settled`` False) when the window's last sample is
  still outside the band;
* ``itae`` = int (t - t_step) |y - y_f| dt and ``ise`` = int (y - y_f)^2 dt
  over the window (trapezoid rule on the grid);
* ``zero_crossings``: sign changes of y - y_f, ignoring samples within a noise
  floor of 1e-3 of the peak deviation (so rounding-level wiggles around a
  settled value are not counted as oscillations).

y_f = 0 for df, dPtie and ACE: with the integral of ACE_i in every area a
stable loop ends at ACE_i = 0 for all i, hence equal frequencies, hence (sum_i
dPtie_i = 0 being conserved, Eq. (1)) df = 0 and dPtie_i = 0. It is the
target, not read from the window's last sample, so a response still moving
at the end of its window is reported as not settled rather than settled on
a wrong value.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from .cases import Case

BAND = 0.02
NOISE_FLOOR = 1e-3
SIGNALS = ("df", "dPtie", "ACE")
UNITS = {"df": "Hz", "dPtie": "pu", "ACE": "pu"}
METRICS_NAME = "metrics.csv"
COLUMNS = ["design", "area", "signal", "unit", "step", "step_time", "window_end", "step_areas", "step_pu",
           "peak", "t_peak", "final_value", "band", "settled", "settling_time", "itae", "ise",
           "zero_crossings", "end_value"]


# --------------------------------------------------------------------------- pure metric functions

def peak(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(max |y|, time of the first sample attaining it)."""
    k = int(np.argmax(np.abs(y)))
    return float(abs(y[k])), float(t[k])


def settling_time(t: np.ndarray, y: np.ndarray, final: float = 0.0, band: float = BAND) -> float:
    """Time after which |y - final| stays <= band * max|y - final|; NaN if the last sample is outside.

    The exit from the band is located by linear interpolation between the last
    sample outside and the first one inside, so the result is not quantised
    to the grid (error O(dt^2) instead of O(dt)).
    """
    dev = np.abs(y - final)
    limit = band * dev.max()
    outside = np.nonzero(dev > limit)[0]
    if outside.size == 0:
        return float(t[0])
    k = outside[-1]
    if k == len(t) - 1:
        return float("nan")
    frac = (dev[k] - limit) / (dev[k] - dev[k + 1])
    return float(t[k] + frac * (t[k + 1] - t[k]))


def itae(t: np.ndarray, y: np.ndarray, final: float = 0.0, t0: float | None = None) -> float:
    """int (t - t0) |y - final| dt, trapezoid rule (t0 defaults to t[0])."""
    t0 = t[0] if t0 is None else t0
    return float(np.trapezoid((t - t0) * np.abs(y - final), t))


def ise(t: np.ndarray, y: np.ndarray, final: float = 0.0) -> float:
    """int (y - final)^2 dt, trapezoid rule."""
    return float(np.trapezoid((y - final) ** 2, t))


def zero_crossings(y: np.ndarray, final: float = 0.0, floor: float = NOISE_FLOOR) -> int:
    """Sign changes of y - final, skipping samples with |y - final| <= floor * max|y - final|."""
    dev = y - final
    scale = np.abs(dev).max()
    if scale == 0.0:
        return 0
    s = np.sign(dev[np.abs(dev) > floor * scale])
    return int(np.count_nonzero(s[1:] != s[:-1]))


@dataclass(frozen=True)
class StepMetrics:
    peak: float
    t_peak: float        # after the step (s)
    band: float          # half-width of the settling band (signal units)
    settling_time: float  # after the step (s), NaN if not settled in the window
    itae: float
    ise: float
    zero_crossings: int


def step_metrics(t: np.ndarray, y: np.ndarray, t_step: float, final: float = 0.0) -> StepMetrics:
    """All metrics of one window (t from the step onwards); times relative to t_step."""
    tau = t - t_step
    p, tp = peak(tau, y)
    ts = settling_time(tau, y, final)
    return StepMetrics(peak=p, t_peak=tp, band=BAND * float(np.abs(y - final).max()), settling_time=ts,
                       itae=itae(tau, y, final, t0=0.0), ise=ise(tau, y, final),
                       zero_crossings=zero_crossings(y, final))


# --------------------------------------------------------------------------- windows and tables

def step_windows(case: Case) -> list[tuple[float, float, str, str]]:
    """(start, end, areas, increments) per load step; simultaneous events are one step."""
    times = sorted({d.time for d in case.disturbances})
    out = []
    for j, t0 in enumerate(times):
        t1 = times[j + 1] if j + 1 < len(times) else case.horizon
        evs = [d for d in case.disturbances if d.time == t0]
        out.append((t0, t1, " ".join(str(d.area + 1) for d in evs), " ".join(f"{d.step:+g}" for d in evs)))
    return out


def window_mask(t: np.ndarray, start: float, end: float, last: bool) -> np.ndarray:
    """[start, end) on the grid, closed at the horizon for the last window."""
    eps = 1e-9 * max(1.0, abs(end))
    return (t >= start - eps) & ((t <= end + eps) if last else (t < end - eps))


def frame_metrics(case: Case, design: str, area: int, frame: pd.DataFrame) -> list[dict]:
    """Rows of metrics.csv for one archived topic (``area`` one-based)."""
    t = frame["t"].to_numpy()
    wins = step_windows(case)
    rows = []
    for sig in SIGNALS:
        y_all = frame[sig].to_numpy()
        for j, (t0, t1, areas, steps) in enumerate(wins):
            m = window_mask(t, t0, t1, j == len(wins) - 1)
            r = step_metrics(t[m], y_all[m], t0, 0.0)
            rows.append({"design": design, "area": area, "signal": sig, "unit": UNITS[sig], "step": j + 1,
                         "step_time": t0, "window_end": t1, "step_areas": areas, "step_pu": steps,
                         "peak": r.peak, "t_peak": r.t_peak, "final_value": 0.0, "band": r.band,
                         "settled": bool(np.isfinite(r.settling_time)), "settling_time": r.settling_time,
                         "itae": r.itae, "ise": r.ise, "zero_crossings": r.zero_crossings,
                         "end_value": float(y_all[m][-1])})
    return rows


def archive_metrics(case: Case, archive_path: Path) -> pd.DataFrame:
    from . import archive

    frames = archive.read_topics(archive_path)
    rows = []
    for name in archive.list_topics(archive_path):
        _, design, area = name.split("/")
        rows += frame_metrics(case, design, int(area.removeprefix("area")), frames[name])
    return pd.DataFrame(rows, columns=COLUMNS)


def run(case: Case, outdir: Path) -> list[Path]:
    """Stage: ``outdir/timeseries.mcap`` -> ``outdir/metrics.csv``."""
    from .archive import ARCHIVE_NAME
    from .artifacts import write_csv

    outdir = Path(outdir)
    return [write_csv(outdir / METRICS_NAME, archive_metrics(case, outdir / ARCHIVE_NAME))]
