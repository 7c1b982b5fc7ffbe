"""Figures: written, and what they plot is exactly the archive's and the table's data."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from pipeline.paper import numbering as paper
from pipeline.simulation import archive
from pipeline.report import figures
from pipeline.simulation import simulate
from pipeline.paper.cases import load_case

from simcase import stage_inputs, write_short_case


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig")
    case = load_case(write_short_case(tmp, "case2"))
    out = stage_inputs(tmp / "case2", case, extra_names=("integrated",))
    simulate.run(case, out)
    return case, out


@pytest.fixture(scope="module")
def built(staged):
    """Every figure of the staged case, built once (building and saving dominate this file's time)."""
    case, out = staged
    figs = figures.build(case, archive.read_topics(out / archive.ARCHIVE_NAME), pd.read_csv(out / "eigenvalues.csv"))
    yield figs
    figures.plt.close("all")


@pytest.fixture(scope="module")
def written(staged):
    case, out = staged
    paths = figures.run(case, out)
    return paths, {p.name: p.read_bytes() for p in paths}


def _lines(fig):
    return {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}


def test_files_written(staged, written):
    case, out = staged
    paths, _ = written
    names = figures.figure_names(case)
    assert sorted(p.name for p in paths) == sorted(f"{n}.{e}" for n in names.values() for e in ("png", "svg"))
    for p in paths:
        assert p.parent == out / "figures" and p.stat().st_size > 1000
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        else:
            ET.parse(p)  # well-formed SVG


def test_paper_numbering():
    """File names carry the compiled figure numbers (numbering.tsv), not the source order."""
    class C:
        name = "case1"
    assert figures.figure_names(C) == {"eig": "fig3_eigenvalues", "df": "fig4_frequency_deviation",
                                       "dPtie": "fig5_tie_line_deviation", "u": "case1_control_effort",
                                       "err": "case1_estimation_error"}
    C.name = "case2"
    n = figures.figure_names(C)
    assert (n["eig"], n["df"], n["dPtie"]) == ("fig6_eigenvalues", "fig7_frequency_deviation",
                                               "fig8_tie_line_deviation")
    assert figures._title(C, "eig", "x").startswith("Fig. 6 (redrawn here)")
    C.name = "case9"
    assert figures.figure_names(C)["eig"] == "case9_eigenvalues"   # not a paper figure: no Fig. number


def test_legends_say_what_the_curves_are(built):
    figs = built
    for key, fig in figs.items():
        texts = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
        assert "printed gains (simulated here)" in texts and "our integrated design" in texts, key
        assert not any(ax.get_legend() for ax in fig.axes), key     # legends outside the axes only
    assert figs["eig"]._suptitle.get_text().startswith("Eigenvalues")    # short_case2 is no paper case
    assert figs["u"]._suptitle.get_text().startswith("Not in the paper")


def test_effort_and_error_lines_equal_archive(staged, built):
    """The effort figure draws u - d (u tends to the load d after every step, so u itself is mostly the
    load), the error figure the errors of the unmeasured states dPm and dPv (y = [df, dPtie, int ACE])."""
    case, out = staged
    frames = archive.read_topics(out / archive.ARCHIVE_NAME)   # an independent read of the file
    figs = built
    for key, fields in (("u", ["u_minus_d"]), ("err", ["dPm_err", "dPv_err"])):
        lines = _lines(figs[key])
        assert set(lines) == {f"{t}:{f}" for t in frames for f in fields}
        for gid, ln in lines.items():
            name, field = gid.split(":")
            want = (frames[name]["u"] - frames[name]["d"]) if field == "u_minus_d" else frames[name][field]
            np.testing.assert_array_equal(ln.get_ydata(), want.to_numpy())
    assert not any("df_err" in g or "dPtie_err" in g for g in _lines(figs["err"]))


def _load_steps(frames) -> list[float]:
    """Where any area's load changes, found here from the archive, apart from the figure code."""
    first = sorted(frames)[0].split("/")[1]
    out = set()
    for name, f in frames.items():
        if name.split("/")[1] == first:
            d = f["d"].to_numpy()
            out |= {float(f["t"].iloc[k]) for k in range(1, len(d)) if d[k] != d[k - 1]}
    return sorted(out)


def test_deviation_lines_equal_archive(staged, built):
    case, out = staged
    path = out / archive.ARCHIVE_NAME
    figs = built
    steps = _load_steps(archive.read_topics(path))
    assert steps
    n_cols = 1 + len(steps)
    for key in ("df", "dPtie"):
        lines = _lines(figs[key])
        full = {g: ln for g, ln in lines.items() if "@" not in g}
        assert set(full) == {f"{t}:{key}" for t in archive.list_topics(path)}
        for gid, ln in full.items():
            topic_name = gid.split(":")[0]
            ref = archive.read_topic(path, topic_name)       # independent read of the file
            np.testing.assert_array_equal(ln.get_xdata(), ref["t"].to_numpy())
            np.testing.assert_array_equal(ln.get_ydata(), ref[key].to_numpy())
            area = int(topic_name.rsplit("area", 1)[1])
            assert ln.axes is figs[key].axes[(area - 1) * n_cols]     # each area in its own row
        for ax in figs[key].axes[::n_cols]:
            assert "(Hz)" in ax.get_ylabel() or "(pu)" in ax.get_ylabel()
        assert figs[key].axes[-1].get_xlabel() == "time (s)"


def test_deviation_figures_zoom_on_every_load_step(staged, built):
    """Figs. 4/5 and 7/8: per load step a panel of ZOOM s around it, drawing the archive's samples there."""
    case, out = staged
    frames = archive.read_topics(out / archive.ARCHIVE_NAME)
    steps = _load_steps(frames)
    n_cols = 1 + len(steps)
    t_end = max(float(f["t"].iloc[-1]) for f in frames.values())
    for key in ("df", "dPtie"):
        fig = built[key]
        zoom = {g: ln for g, ln in _lines(fig).items() if "@" in g}
        assert set(zoom) == {f"{t}:{key}@{k}" for t in frames for k in range(1, len(steps) + 1)}
        for gid, ln in zoom.items():
            name, k = gid.split(":")[0], int(gid.split("@")[1])
            lo = steps[k - 1] - figures.ZOOM_BEFORE
            hi = min(lo + figures.ZOOM, t_end)
            t = frames[name]["t"].to_numpy()
            w = (t >= lo) & (t <= hi)
            np.testing.assert_array_equal(ln.get_xdata(), t[w])
            np.testing.assert_array_equal(ln.get_ydata(), frames[name][key].to_numpy()[w])
            area = int(name.rsplit("area", 1)[1])
            ax = fig.axes[(area - 1) * n_cols + k]
            assert ln.axes is ax and ax.get_xlim() == (lo, hi)
            assert hi - lo <= figures.ZOOM
        titles = [fig.axes[k].get_title() for k in range(1, n_cols)]
        assert titles == [f"step {k}: t = {ts:g} s" for k, ts in enumerate(steps, start=1)]
    assert not any("@" in g for g in _lines(built["u"]))          # the effort figure has no zoom


def test_eigen_markers_equal_table(staged, built):
    case, out = staged
    eig = pd.read_csv(out / "eigenvalues.csv")
    fig = built["eig"]
    lines = _lines(fig)
    # Axes: [area controller, global controller, area observer, composite Eq. (14)]: diag(Phi_i) is block
    # diagonal, its eigenvalues are the per-area ones, so the lower right panel draws the composite matrix
    panel = {("area", "controller"): 0, ("global", "controller"): 1, ("area", "observer"): 2,
             ("composite", "closed_loop"): 3}
    scope = eig["scope"].where(~eig["scope"].str.startswith("area"), "area")
    expect = eig[[(s, y) in panel for s, y in zip(scope, eig["system"])]]
    assert set(lines) == {f"{d}/{s}/{y}" for d, s, y in expect[["design", "scope", "system"]].drop_duplicates()
                          .itertuples(index=False)}
    assert any(g.endswith("/composite/closed_loop") for g in lines) and not any("global/observer" in g for g in lines)
    for gid, ln in lines.items():
        d, s, y = gid.split("/")
        rows = expect[(expect.design == d) & (expect.scope == s) & (expect.system == y)]
        np.testing.assert_array_equal(ln.get_xdata(), rows["real"].to_numpy())
        np.testing.assert_array_equal(ln.get_ydata(), rows["imag"].to_numpy())
        assert ln.axes is fig.axes[panel[("area" if s.startswith("area") else s, y)]], gid
    # the panel titled Eq. (14) is the one that shows it
    e14 = f"Eq. ({paper.number('closed-sys2')})"
    assert [e14 in ax.get_title() for ax in fig.axes] == [False, False, False, True]
    # Case 2 strips shaded: controller -30..-1, observer -40..-2 (from the table's strip columns), their union
    # on the composite panel
    spans = []
    for ax in fig.axes:
        xs = [p.get_x() for p in ax.patches] + [p.get_x() + p.get_width() for p in ax.patches]
        spans.append((min(xs), max(xs)))
    cs, os_ = (case.control_strip.a, case.control_strip.b), (case.observer_strip.a, case.observer_strip.b)
    assert spans == [cs, cs, os_, (min(cs[0], os_[0]), max(cs[1], os_[1]))]
    assert all(ax.get_xscale() == "symlog" for ax in fig.axes)
    # The conserved mode is circled where the interconnected loop is drawn, once per design and panel
    cons = eig[eig["mode"].astype(str) == "conserved_tie_sum"]
    rings = [ln for ax in fig.axes for ln in ax.get_lines() if not ln.get_gid() and ln.get_marker() == "o"]
    assert cons["design"].nunique() > 0
    for k in (1, 3):
        assert sum(r.axes is fig.axes[k] for r in rings) == cons["design"].nunique()
    assert all(r.axes in (fig.axes[1], fig.axes[3]) for r in rings)
    assert fig.axes[0].get_xlabel().startswith("Re") and "(1/s" in fig.axes[0].get_xlabel()


def test_no_strip_no_shading(tmp_path):
    case = load_case(write_short_case(tmp_path, "case1"))
    out = stage_inputs(tmp_path / "out", case)
    fig = figures.eigen_figure(pd.read_csv(out / "eigenvalues.csv"), "x")
    figures.plt.close(fig)
    assert all(not ax.patches for ax in fig.axes)
    assert not any("strip" in t.get_text() for lg in fig.legends for t in lg.get_texts())


def test_deterministic_bytes(staged, written):
    case, out = staged
    first = written[1]
    second = {p.name: p.read_bytes() for p in figures.run(case, out)}
    figures.plt.close("all")
    assert first == second
    svgs = [v for k, v in first.items() if k.endswith(".svg")]
    assert svgs and not any(b"<dc:date>" in v for v in svgs)


def test_sensitivity_figure_plots_the_itae_ratio_against_gamma(staged, tmp_path, monkeypatch):
    """The study's figure is a line of integrated / separated ITAE against gamma (log axes, 1 marked), its
    points the table's comparable line cells; uncertified cells are crosses, since they have no ratio; every
    varied choice has its own marker at its gamma (just right of it), in the legend, hollow on the lower
    edge where it is not comparable."""
    from pipeline.studies import plots
    case, _ = staged
    drawn = []
    monkeypatch.setattr(plots, "save", lambda fig, stem: drawn.append(fig) or [])
    grid = pd.DataFrame({
        "cell": [1, 2, 3, 4, 5, 6, 7, 8],
        "axis": ["gamma", "gamma", "gamma", "gamma", "observer_weight", "observer_weight", "outputs", "outputs"],
        "value": ["0.5", "0.7", "1", "2", "0.0001", "0.01", "identity", "identity"],
        "gamma": [0.5, 0.7, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0],
        "itae_ratio": [np.nan, 0.8, 4.3, 1.2, 4.1, 0.9, np.nan, 0.5], "peak_ratio": [np.nan, 0.9, 1.6, 1.1, 1.5, 0.9,
                                                                                   np.nan, 0.8],
        "verdict": ["not_comparable", "integrated", "separated", "separated", "separated", "integrated",
                    "not_comparable", "integrated"],
        "reason": ["separated_uncertified", "", "", "", "", "", "both_uncertified", ""]})
    plots.sensitivity_figure(case, grid, tmp_path / "sensitivity")
    (fig,) = drawn
    ax = fig.axes[0]
    lines = {}
    for ln in ax.get_lines():
        if ln.get_gid():
            lines.setdefault(ln.get_gid(), []).append(ln)
    comp = grid[(grid["axis"] == "gamma") & (grid["verdict"] != "not_comparable")].sort_values("gamma")
    (itae,) = lines["itae_ratio/gamma"]
    np.testing.assert_array_equal(itae.get_xdata(), comp["gamma"].to_numpy())
    np.testing.assert_array_equal(itae.get_ydata(), comp["itae_ratio"].to_numpy())
    np.testing.assert_array_equal(lines["itae_ratio/gamma/not_comparable"][0].get_xdata(), [0.5])
    assert ax.get_xscale() == ax.get_yscale() == "log" and not ax.images       # a line plot, not a heat map
    assert any(np.allclose(ln.get_ydata(), 1.0) for ln in ax.get_lines() if not ln.get_gid())
    # the varied cells: one marker per choice, at its ratio, just right of its gamma (the line's points stay put)
    (lo,) = lines["varied/observer_weight=0.0001"]
    (hi,) = lines["varied/observer_weight=0.01"]
    assert lo.get_ydata()[0] == 4.1 and hi.get_ydata()[0] == 0.9 and lo.get_marker() != hi.get_marker()
    assert 1.0 < lo.get_xdata()[0] < hi.get_xdata()[0] < 2 ** 0.5
    (out,) = lines["varied/outputs=identity"]
    assert out.get_xdata()[0] > 2.0 and out.get_ydata()[0] == 0.5
    (nc,) = lines["varied/outputs=identity/not_comparable"]
    assert 1.0 < nc.get_xdata()[0] < 2 ** 0.5 and nc.get_mfc() == "none"
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert {"observer_weight = 0.0001", "observer_weight = 0.01", "C_x, C_e = identity"} <= set(labels)
    figures.plt.close(fig)
