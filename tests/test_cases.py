"""Validation of case, system and published-gain files: one rule, one test."""
import re
import subprocess
import sys

import pytest

from conftest import CASES, ROOT
from pipeline.cases import load_any, load_case, load_system
from pipeline.errors import InputError


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def case_dir(tmp_path):
    for f in ("three_area.toml", "case2.toml", "published_case2.toml", "case1.toml", "published_case1.toml"):
        (tmp_path / f).write_text((CASES / f).read_text())
    return tmp_path


def _edit(path, old, new, count=1):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))
    return path


def _err(path, loader=load_case) -> InputError:
    with pytest.raises(InputError) as exc:
        loader(path)
    return exc.value


def test_paper_cases_are_valid():
    for p in CASES.glob("*.toml"):
        load_any(p)


@pytest.mark.parametrize("old,new,field,problem", [
    ("T_g = 0.1\n", "T_g = -0.1\n", "area[1].T_g", "must be > 0"),
    ("M = 12.0\n", "M = 0.0\n", "area[2].M", "must be > 0"),
    ("T_ch = 0.3\n", 'T_ch = "fast"\n', "area[1].T_ch", "must be a number"),
    ("beta = 1.0\n", "beta = 1.0\nbias = 2\n", "area[1].bias", "unknown key"),
    ("[0.1986, 0.0,    0.1830]", "[0.1987, 0.0,    0.1830]", "tie_lines.T[1][2]", "symmetric"),
    ("[0.2148, 0.1830, 0.0]", "[0.2148, 0.1830]", "tie_lines.T", "different lengths"),
    ("[0.0,    0.1986, 0.2148]", "[0.5,    0.1986, 0.2148]", "tie_lines.T", "diagonal"),
    ("[0.0,    0.1986, 0.2148],\n", "", "tie_lines.T", "must be 3x3"),
])
def test_system_rules(case_dir, old, new, field, problem):
    p = _edit(case_dir / "three_area.toml", old, new)
    err = _err(p, load_system)
    assert err.field == field and problem in err.problem
    assert str(err).startswith(str(p))


@pytest.mark.parametrize("old,new,field,problem", [
    ("\ngamma = 1.0", "\ngamma = 0.0", "synthesis.gamma", "must be > 0"),
    ("\neps1 = 1.0e-4", "\neps1 = true", "synthesis.eps1", "must be a number"),
    ("control = { a = -30.0, b = -1.0 }", "control = { a = -1.0, b = -30.0 }", "regions.control", "a < b"),
    ("observer = { a = -40.0, b = -2.0 }", "observer = { a = -40.0, b = 2.0 }", "regions.observer.b", "b < 0"),
    ("control = { a = -30.0, b = -1.0 }", "control = { a = -30.0, b = -1.0, c = 0 }", "regions.control.c",
     "unknown key"),
    ("time = 45.0\narea = 1", "time = 75.0\narea = 1", "disturbance[4].time", "must lie in [0, horizon=60)"),
    ("time = 5.0\narea = 1", "time = -1.0\narea = 1", "disturbance[1].time", "must lie in"),
    ("area = 3\nstep = -0.12", "area = 4\nstep = -0.12", "disturbance[3].area", "no such area 4"),
    ("area = 3\nstep = -0.12", "area = 0\nstep = -0.12", "disturbance[3].area", "no such area 0"),
    ("area = 3\nstep = -0.12", "area = 2.5\nstep = -0.12", "disturbance[3].area", "integer"),
    ("step = 0.1\n", "step = 0.1\nduration = 3\n", "disturbance[1].duration", "unknown key"),
    ("horizon = 60.0", "horizon = 60.0\nsolver = 'rk4'", "simulation.solver", "unknown key"),
    ("dt = 0.01", "dt = 0.007", "simulation.dt", "whole steps"),
    ("dt = 0.01", "dt = 0", "simulation.dt", "must be > 0"),
    ("theorem = 3", "theorem = 4", "theorem", "must be 2"),
    ("theorem = 3", "theorem = 2", "regions", "no eigenvalue regions"),
    ('name = "case2"', 'name = "case2"\ncolour = "red"', "colour", "unknown key"),
    ('system = "three_area.toml"', 'system = "missing.toml"', "<file>", "no such file"),
    ("[regions]\n", "[regions]\n[regions.extra]\n", "regions.extra", "unknown key"),
    ("time = 30.0\narea = 3", "time = 3.0\narea = 3", "disturbance", "time order"),
])
def test_case_rules(case_dir, old, new, field, problem):
    p = _edit(case_dir / "case2.toml", old, new)
    err = _err(p)
    assert err.field == field, str(err)
    assert problem in err.problem, str(err)


def test_missing_field(case_dir):
    p = _edit(case_dir / "case2.toml", "\neps2 = 1.0e-3\n", "\n")
    err = _err(p)
    assert (err.field, err.problem) == ("synthesis.eps2", "missing")


def test_theorem3_needs_both_strips(case_dir):
    p = _edit(case_dir / "case2.toml", "observer = { a = -40.0, b = -2.0 }\n", "")
    assert _err(p).field == "regions"


def test_not_toml(case_dir):
    p = _write(case_dir, "broken.toml", "name = [unclosed\n")
    assert _err(p).field == "<toml>"


@pytest.mark.parametrize("old,new,field,problem", [
    ('K = [["139.4504"', 'K = [["139.45x4"', "area1.K[1][1]", "not a number"),
    ('K = [["139.4504"', "K = [[139.4504", "area1.K[1][1]", "printed number as a string"),
    ('["0.4969", "0", "0", "0.4975", "-39.7847"],', '["0.4969", "0", "0", "0.4975"],', "area1.N", "must be 5x5"),
    ("[area3]", "[area4]", "area4", "unknown key"),
])
def test_published_rules(case_dir, old, new, field, problem):
    _edit(case_dir / "published_case1.toml", old, new)
    err = _err(case_dir / "case1.toml")
    assert err.field == field and problem in err.problem, str(err)
    assert err.file.endswith("published_case1.toml")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "pipeline", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def test_cli_check_valid_file():
    r = _cli("check", str(CASES / "case2.toml"))
    assert r.returncode == 0 and "valid" in r.stdout


def test_cli_check_broken_file_one_line_exit_2(case_dir):
    p = _edit(case_dir / "case2.toml", "control = { a = -30.0, b = -1.0 }", "control = { a = -1.0, b = -30.0 }")
    r = _cli("check", str(p))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert re.search(r"case2\.toml: regions\.control: strip needs a < b", lines[0])


def test_cli_reproduce_writes_nothing_on_bad_case(case_dir, tmp_path):
    _edit(case_dir / "case1.toml", "\ngamma = 7.5", "\ngamma = -7.5")
    out = tmp_path / "out"
    r = _cli("reproduce", "--cases", str(case_dir), "--out", str(out))
    assert r.returncode == 2 and "synthesis.gamma" in r.stderr
    assert not out.exists() or not any(out.rglob("*.csv"))
