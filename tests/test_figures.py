"""Figures: written, and what they plot is exactly the archive's and the table's data."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from pipeline import archive, figures, simulate
from pipeline.cases import load_case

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
    case, out = staged
    frames = archive.read_topics(out / archive.ARCHIVE_NAME)   # an independent read of the file
    figs = built
    for key, fields in (("u", ["u"]), ("err", ["df_err", "dPtie_err"])):
        lines = _lines(figs[key])
        assert set(lines) == {f"{t}:{f}" for t in frames for f in fields}
        for gid, ln in lines.items():
            name, field = gid.split(":")
            np.testing.assert_array_equal(ln.get_ydata(), frames[name][field].to_numpy())


def test_deviation_lines_equal_archive(staged, built):
    case, out = staged
    path = out / archive.ARCHIVE_NAME
    figs = built
    for key in ("df", "dPtie"):
        lines = _lines(figs[key])
        assert set(lines) == {f"{t}:{key}" for t in archive.list_topics(path)}
        for gid, ln in lines.items():
            topic_name = gid.split(":")[0]
            ref = archive.read_topic(path, topic_name)       # independent read of the file
            np.testing.assert_array_equal(ln.get_xdata(), ref["t"].to_numpy())
            np.testing.assert_array_equal(ln.get_ydata(), ref[key].to_numpy())
            area = int(topic_name.rsplit("area", 1)[1])
            assert ln.axes is figs[key].axes[area - 1]     # each area in its own panel
        for ax in figs[key].axes:
            assert "(Hz)" in ax.get_ylabel() or "(pu)" in ax.get_ylabel()
        assert figs[key].axes[-1].get_xlabel() == "time (s)"


def test_eigen_markers_equal_table(staged, built):
    case, out = staged
    eig = pd.read_csv(out / "eigenvalues.csv")
    fig = built["eig"]
    lines = _lines(fig)
    expect = eig[(eig.scope.str.startswith("area") | (eig.scope == "global"))
                 & eig.system.isin(["controller", "observer"])]
    assert set(lines) == {f"{d}/{s}/{y}" for d, s, y in expect[["design", "scope", "system"]].drop_duplicates()
                          .itertuples(index=False)}
    for gid, ln in lines.items():
        d, s, y = gid.split("/")
        rows = expect[(expect.design == d) & (expect.scope == s) & (expect.system == y)]
        np.testing.assert_array_equal(ln.get_xdata(), rows["real"].to_numpy())
        np.testing.assert_array_equal(ln.get_ydata(), rows["imag"].to_numpy())
    # Axes: [area controller, global controller, area observer, global observer]; each line on its own panel
    panel = {("controller", True): 0, ("controller", False): 1, ("observer", True): 2, ("observer", False): 3}
    for gid, ln in lines.items():
        d, s, y = gid.split("/")
        assert ln.axes is fig.axes[panel[(y, s.startswith("area"))]], gid
    # Case 2 strips shaded: controller -30..-1, observer -40..-2 (from the table's strip columns).
    spans = []
    for ax in fig.axes:
        xs = [p.get_x() for p in ax.patches] + [p.get_x() + p.get_width() for p in ax.patches]
        spans.append((min(xs), max(xs)))
    cs, os_ = (case.control_strip.a, case.control_strip.b), (case.observer_strip.a, case.observer_strip.b)
    assert spans == [cs, cs, os_, os_]
    assert all(ax.get_xscale() == "symlog" for ax in fig.axes)
    # The conserved mode is circled on the global controller panel only, once per design
    cons = eig[eig["mode"].astype(str) == "conserved_tie_sum"]
    rings = [ln for ax in fig.axes for ln in ax.get_lines() if not ln.get_gid() and ln.get_marker() == "o"]
    assert len(rings) == cons["design"].nunique() > 0 and all(r.axes is fig.axes[1] for r in rings)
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
    points the table's comparable cells; uncertified cells are crosses, since they have no ratio."""
    from pipeline.studies import plots
    case, _ = staged
    drawn = []
    monkeypatch.setattr(plots, "save", lambda fig, stem: drawn.append(fig) or [])
    grid = pd.DataFrame({
        "axis": ["gamma", "gamma", "both", "gamma", "eps", "eps", "eps"],
        "gamma": [0.5, 0.7, 1.0, 2.0, 1.0, 1.0, 1.0],
        "eps1": [1e-4, 1e-4, 1e-4, 1e-4, 1e-5, 1e-3, 1e-3], "eps2": [1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-2],
        "itae_ratio": [np.nan, 0.8, 4.3, 1.2, 4.1, 3.9, np.nan], "peak_ratio": [np.nan, 0.9, 1.6, 1.1, 1.5, 1.4, np.nan],
        "verdict": ["not_comparable", "integrated", "separated", "separated", "separated", "separated",
                    "not_comparable"],
        "reason": ["separated_uncertified", "", "", "", "", "", "integrated_uncertified"]})
    plots.sensitivity_figure(case, grid, tmp_path / "sensitivity")
    (fig,) = drawn
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines() if ln.get_gid()}
    comp = grid[grid["axis"].isin(["gamma", "both"]) & (grid["verdict"] != "not_comparable")].sort_values("gamma")
    np.testing.assert_array_equal(lines["itae_ratio/gamma"].get_xdata(), comp["gamma"].to_numpy())
    np.testing.assert_array_equal(lines["itae_ratio/gamma"].get_ydata(), comp["itae_ratio"].to_numpy())
    np.testing.assert_array_equal(lines["itae_ratio/gamma/not_comparable"].get_xdata(), [0.5])
    assert ax.get_xscale() == ax.get_yscale() == "log" and not ax.images       # a line plot, not a heat map
    assert any(np.allclose(ln.get_ydata(), 1.0) for ln in ax.get_lines() if not ln.get_gid())
    right = {ln.get_gid(): ln for ln in fig.axes[1].get_lines() if ln.get_gid()}
    np.testing.assert_array_equal(right["itae_ratio/eps2=0.001"].get_xdata(), [1e-5, 1e-4, 1e-3])
    np.testing.assert_array_equal(right["itae_ratio/eps2=0.01/not_comparable"].get_xdata(), [1e-3])
    figures.plt.close(fig)
