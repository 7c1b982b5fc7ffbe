"""Metric functions against closed-form responses, and the metrics stage.

Tolerances are a priori error bounds of the discretisation, not fitted:
trapezoid rule on [0, T] with step h: |E| <= T h^2 / 12 max|f''| (plus, for a
|.| integrand, at most h^2 max|g'| per kink); a sampled maximum lies within
one step of the true one; linear interpolation of a band exit: |E| <= h^2/8
max|y''| / |y'| at the exit.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import brentq

from pipeline.simulation import metrics

H = 1e-3  # grid step of the closed-form tests (s)


# --------------------------------------------------------------------------- first order

TAU, T1 = 2.0, 40.0


def first_order():
    t = np.arange(0.0, T1 + H / 2, H)
    return t, 1.0 - np.exp(-t / TAU)


def test_first_order_settling_time():
    t, y = first_order()
    # |y - 1| = e^{-t/tau} <= 0.02 * 1  <=>  t >= tau ln 50
    bound = H**2 / 8 * (1 / TAU**2) / (0.02 / TAU)
    assert metrics.settling_time(t, y, final=1.0) == pytest.approx(TAU * np.log(50), abs=bound)


def test_first_order_ise_itae():
    t, y = first_order()
    tail = np.exp(-T1 / TAU)
    ise_exact = TAU / 2 * (1 - tail**2)                                   # int_0^T e^{-2t/tau}
    itae_exact = TAU**2 * (1 - tail * (1 + T1 / TAU))                     # int_0^T t e^{-t/tau}
    assert metrics.ise(t, y, 1.0) == pytest.approx(ise_exact, abs=T1 * H**2 / 12 * 4 / TAU**2)
    assert metrics.itae(t, y, 1.0) == pytest.approx(itae_exact, abs=T1 * H**2 / 12 * 2 / TAU)


def test_first_order_no_crossings_and_peak():
    t, y = first_order()
    assert metrics.zero_crossings(y, 1.0) == 0
    p, tp = metrics.peak(t, y)
    assert p == y[-1] and tp == t[-1]   # monotone: largest at the end


# --------------------------------------------------------------------------- damped second order

ZETA, WN, T2 = 0.3, 2.0, 30.0
WD = WN * np.sqrt(1 - ZETA**2)
SIG = ZETA * WN
C = 1 / np.sqrt(1 - ZETA**2)      # |e^{(k)}| <= C wn^k for the error below


def second_order():
    """Unit step of wn^2 / (s^2 + 2 zeta wn s + wn^2): y = 1 - e(t)."""
    t = np.arange(0.0, T2 + H / 2, H)
    e = np.exp(-SIG * t) * (np.cos(WD * t) + ZETA * C * np.sin(WD * t))
    return t, 1.0 - e


def err(t):
    return np.exp(-SIG * t) * (np.cos(WD * t) + ZETA * C * np.sin(WD * t))


def test_second_order_peak():
    t, y = second_order()
    p, tp = metrics.peak(t, y)
    assert tp == pytest.approx(np.pi / WD, abs=H)
    # y' = 0 at the peak, so the nearest sample is off by <= |y''| (H/2)^2 / 2
    assert p == pytest.approx(1 + np.exp(-ZETA * np.pi * C), abs=C * WN**2 * H**2 / 8)


def test_second_order_settling_time():
    t, y = second_order()
    # Last exit of |e| from 0.02 (max|e| = 1 at t = 0): in the last lobe whose
    # extremum e^{-sig m pi/wd} (at t = m pi/wd) exceeds 0.02, after that extremum.
    m = int(np.floor(np.log(1 / 0.02) / (SIG * np.pi / WD)))
    t_ext = m * np.pi / WD
    phi = np.arctan(ZETA * C)
    t_zero = (np.pi / 2 + phi + m * np.pi) / WD          # next zero of e after the extremum
    exact = brentq(lambda s: abs(err(s)) - 0.02, t_ext, t_zero, xtol=1e-14)
    slope = abs((err(exact + 1e-6) - err(exact - 1e-6)) / 2e-6)
    bound = H**2 / 8 * C * WN**2 / slope
    assert metrics.settling_time(t, y, final=1.0) == pytest.approx(exact, abs=bound)


def test_second_order_ise_itae():
    t, y = second_order()
    # ISE to infinity, (1 + 4 zeta^2) / (4 zeta wn), minus a tail <= C^2 e^{-2 sig T} / (2 sig)
    ise_inf = (1 + 4 * ZETA**2) / (4 * ZETA * WN)
    tail = C**2 * np.exp(-2 * SIG * T2) / (2 * SIG)
    bound = T2 * H**2 / 12 * 4 * C**2 * WN**2 + tail
    assert metrics.ise(t, y, 1.0) == pytest.approx(ise_inf, abs=bound)
    # ITAE in closed form: e = Re(c e^{lam t}), int t e = Re(c e^{lam t} (t/lam - 1/lam^2)),
    # summed with alternating signs between the zeros of e.
    lam = -SIG + 1j * WD
    c = 1 - 1j * ZETA * C
    F = lambda s: (c * np.exp(lam * s) * (s / lam - 1 / lam**2)).real  # noqa: E731
    phi = np.arctan(ZETA * C)
    zeros = [(np.pi / 2 + phi + k * np.pi) / WD for k in range(100)]
    edges = [0.0] + [z for z in zeros if z < T2] + [T2]
    exact = sum(abs(F(b) - F(a)) for a, b in zip(edges[:-1], edges[1:]))
    kinks = len(edges) - 2
    bound = T2 * H**2 / 12 * (2 * C * WN + T2 * C * WN**2) + kinks * H**2 * (C + T2 * C * WN)
    assert exact > 1.0 and bound < 1e-2 * exact   # the bound is tight enough to mean something
    assert metrics.itae(t, y, 1.0) == pytest.approx(exact, abs=bound)


def test_second_order_zero_crossings():
    # Own damping: with zeta = 0.3 one lobe peaks within 1 % of the noise floor,
    # where the expected count would hinge on rounding; 0.25 keeps every lobe
    # >= 30 % away from it (checked below).
    zeta = 0.25
    sig, wd = zeta * WN, WN * np.sqrt(1 - zeta**2)
    c = 1 / np.sqrt(1 - zeta**2)
    t = np.arange(0.0, T2 + H / 2, H)
    y = 1 - np.exp(-sig * t) * (np.cos(wd * t) + zeta * c * np.sin(wd * t))
    # Crossing k (zero t_k) is seen when the lobe after it, of extremum
    # e^{-sig (k+1) pi / wd}, rises above the noise floor 1e-3 (max|e| = 1).
    phi = np.arctan(zeta * c)
    lobes = np.exp(-sig * np.arange(1, 60) * np.pi / wd)
    zeros = (np.pi / 2 + phi + np.arange(59) * np.pi) / wd
    seen = (lobes > metrics.NOISE_FLOOR) & (zeros < T2)
    assert np.min(np.abs(lobes / metrics.NOISE_FLOOR - 1)) > 0.3   # no lobe at the edge of the floor
    assert metrics.zero_crossings(y, 1.0) == int(seen.sum()) == 8


def test_rounding_noise_is_not_an_oscillation():
    t = np.arange(0.0, 20.0, 0.01)
    y = np.exp(-t) * 1e-3 + np.random.default_rng(1).normal(scale=1e-18, size=t.size)
    assert metrics.zero_crossings(y) == 0
    assert metrics.zero_crossings(np.sin(t)) == 6  # and real ones are counted


def test_not_settled_is_nan():
    t = np.linspace(0, 1, 101)
    assert np.isnan(metrics.settling_time(t, np.exp(-t)))        # still 37 % of peak at the end
    assert metrics.settling_time(t, np.zeros_like(t)) == 0.0       # nothing to settle


# --------------------------------------------------------------------------- stage

def test_metrics_stage(tmp_path):
    from pipeline.simulation import simulate
    from pipeline.paper.cases import load_case
    from simcase import stage_inputs, write_short_case

    case = load_case(write_short_case(tmp_path, "case2", horizon=12.0,
                                      events=((1.0, 1, 0.1), (6.0, 2, 0.1), (6.0, 3, -0.05))))
    out = stage_inputs(tmp_path / "out", case, extra_names=("separated",))
    simulate.run(case, out)
    (path,) = metrics.run(case, out)
    m = pd.read_csv(path)
    assert list(m.columns) == metrics.COLUMNS
    per_window = len(metrics.SIGNALS) * 9 + 3 + 1          # responses x 9 metrics, 3 effort, 1 load increment
    assert len(m) == 2 * 3 * 2 * per_window                # designs x areas x steps (6 s events grouped)
    assert not m.duplicated(["design", "area", "signal", "step", "metric"]).any()   # one value per cell
    assert m["unit"].notna().all() and (m.loc[m.metric == "itae", "unit"] != "").all()
    inc = m[(m.signal == "d") & (m.design == "published")].set_index(["area", "step"])["value"]
    assert inc.to_dict() == {(1, 1): 0.1, (1, 2): 0.0, (2, 1): 0.0, (2, 2): 0.1, (3, 1): 0.0, (3, 2): -0.05}
    # The duplicate design has identical gains: identical metrics.
    a = m[m.design == "published"].drop(columns="design").reset_index(drop=True)
    b = m[m.design == "separated"].drop(columns="design").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b)
    # Cross-check rows against the archive by hand.
    from pipeline.simulation.archive import read_topic
    f = read_topic(out / "timeseries.mcap", "/published/area1")
    w = f[(f.t >= 1.0) & (f.t < 6.0)]
    row = metrics.wide(m).set_index(["design", "area", "signal", "step"]).loc[("published", 1, "df", 1)]
    assert row.peak == np.abs(w.df).max()
    assert row.t_peak == pytest.approx(w.t.iloc[np.argmax(np.abs(w.df.to_numpy()))] - 1.0, abs=1e-12)
    u = metrics.wide(m).set_index(["design", "area", "signal", "step"]).loc[("published", 1, "u", 1)]
    assert u.peak == np.abs(w.u).max()
    assert u.peak_rate == np.max(np.abs(np.diff(w.u.to_numpy()) / np.diff(w.t.to_numpy())))


# --------------------------------------------------------------------------- effort and the shared band

def test_effort_metrics_of_a_sine():
    """u = a sin(w t) on [0, T] with T = 3 periods: peak a, peak |du/dt| = a w, int u^2 = a^2 T / 2.

    Error bounds: the sampled maximum of a sine within one step of its crest
    is >= a cos(w h / 2) >= a (1 - (w h)^2 / 8); a forward difference is the
    derivative's mean over one step, so within a w (w h)^2 / 6 of a w at its
    best sample (a w cos(w h / 2) sinc); the trapezoid rule on whole periods
    of a trigonometric polynomial is exact up to round-off.
    """
    a, w = 0.3, 2.0
    T = 3 * 2 * np.pi / w
    t = np.linspace(0.0, T, 4001)
    h = t[1] - t[0]
    u = a * np.sin(w * t)
    m = metrics.effort_metrics(t, u)
    assert m["peak"] == pytest.approx(a, abs=a * (w * h) ** 2 / 8)
    assert m["peak_rate"] == pytest.approx(a * w, abs=a * w * (w * h) ** 2 / 6)
    assert m["integral_u2"] == pytest.approx(a ** 2 * T / 2, rel=1e-12)
    # and they are not just "some number": a doubled amplitude doubles peak and rate, quadruples energy
    m2 = metrics.effort_metrics(t, 2 * u)
    assert m2["peak"] == 2 * m["peak"] and m2["peak_rate"] == 2 * m["peak_rate"]
    assert m2["integral_u2"] == pytest.approx(4 * m["integral_u2"], rel=1e-12)


def _frames(scales: dict[str, float], t_end=10.0, dt=0.01):
    """Two-area toy archive: df = s e^{-t} sin(3 t) after a step at 1 s, for each design's scale s."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    tau = np.clip(t - 1.0, 0.0, None)
    out = {}
    for d, s in scales.items():
        for a in (1, 2):
            y = s * np.exp(-tau) * np.sin(3 * tau)
            f = pd.DataFrame({"t": t, "df": y, "dPtie": y, "ACE": y, "u": -y})
            out[(d, a)] = f
    return out


def _toy_case(events=((1.0, 0, 0.1),), horizon=10.0):
    from types import SimpleNamespace
    return SimpleNamespace(disturbances=[SimpleNamespace(time=t, area=a, step=s) for t, a, s in events],
                           horizon=horizon)


def test_band_is_two_percent_of_the_printed_gains_peak_for_every_design():
    m = metrics.wide(metrics.frames_metrics(_toy_case(), _frames({"published": 1.0, "small": 0.1})))
    df = m[(m.signal == "df") & (m.area == 1)].set_index("design")
    ref = df.loc["published", "peak"]
    assert df.loc["small", "peak"] == pytest.approx(0.1 * ref)
    assert (df["band"] == metrics.BAND * ref).all()                 # one yardstick for both designs
    # the smaller response enters the shared band sooner (with its own 2 % band it would settle at the same time)
    assert df.loc["small", "settling_time"] < df.loc["published", "settling_time"]
    own = metrics.settling_time(np.arange(0, 9.0, 0.01), 0.1 * np.exp(-np.arange(0, 9.0, 0.01))
                                * np.sin(3 * np.arange(0, 9.0, 0.01)))
    assert own == pytest.approx(df.loc["published", "settling_time"], abs=0.011)


def test_band_falls_back_to_the_largest_peak_without_printed_gains():
    m = metrics.wide(metrics.frames_metrics(_toy_case(), _frames({"a": 0.5, "b": 2.0})))
    df = m[(m.signal == "df") & (m.area == 1)].set_index("design")
    assert (df["band"] == metrics.BAND * df.loc["b", "peak"]).all()


def test_zero_load_step_gives_numbers_not_errors():
    case = _toy_case(events=((1.0, 0, 0.0),))
    m = metrics.wide(metrics.frames_metrics(case, _frames({"published": 0.0})))
    df = m[m.signal == "df"]
    assert (df["peak"] == 0).all() and (df["band"] == 0).all() and (df["settling_time"] == 0).all()
    assert (m[m.signal == "d"]["increment"] == 0).all()


def test_wide_has_one_row_per_cell_and_one_column_per_metric():
    m = metrics.frames_metrics(_toy_case(), _frames({"published": 1.0, "other": 0.5}))
    w = metrics.wide(m)
    assert len(w) == 2 * 2 * (len(metrics.SIGNALS) + 2)        # designs x areas x (responses, u, d)
    assert {"peak", "settling_time", "peak_rate", "integral_u2", "increment"} <= set(w.columns)
    r = w.set_index(["design", "area", "signal", "step"]).loc[("other", 2, "df", 1)]
    cell = m[(m.design == "other") & (m.area == 2) & (m.signal == "df") & (m.metric == "peak")]["value"].item()
    assert r["peak"] == cell
    assert len(metrics.wide(pd.concat([m, m.iloc[:3]]))) == len(w)  # a repeated cell does not break readers
