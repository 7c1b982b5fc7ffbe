"""Validation of case, system and published-gain files: one rule, one test."""
import json
import re
import subprocess
import sys

import pytest

from conftest import CASES, ROOT
from pipeline.paper.cases import MAX_LOAD_STEPS, load_any, load_case, load_cases, load_system
from pipeline.infra.errors import InputError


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


# --------------------------------------------------------------------------- issue 11: names, paths, physics, bounds

@pytest.mark.parametrize("name", ["../../escaped", "reference/case1", "Case1", "a b", "a$x$", "a\u0000b", "",
                                  "x" * 41, "-lead", "é"])
def test_case_name_must_match_the_pattern(case_dir, name):
    p = _edit(case_dir / "case2.toml", 'name = "case2"', f"name = {json.dumps(name)}")
    err = _err(p)
    assert err.field == "name", str(err)


@pytest.mark.parametrize("name", ["reference", "report", "manifest"])
def test_reserved_case_names_are_refused(case_dir, name):
    err = _err(_edit(case_dir / "case2.toml", 'name = "case2"', f'name = "{name}"'))
    assert err.field == "name" and "reserved" in err.problem


def test_duplicate_case_name_is_refused_before_anything_runs(case_dir, tmp_path):
    (case_dir / "case3.toml").write_text((case_dir / "case1.toml").read_text().replace("gamma = 7.5", "gamma = 8.0"))
    with pytest.raises(InputError, match="already the name of case1.toml") as exc:
        load_cases(case_dir)
    assert exc.value.file.endswith("case3.toml")
    with pytest.raises(InputError, match="already the name"):
        load_any(case_dir / "case3.toml")                  # `check` sees it too
    from pipeline.run.stages import run_all
    with pytest.raises(InputError):
        run_all(case_dir, tmp_path / "out")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value,problem", [('"../three_area.toml"', "outside the case folder"),
                                           ('"/etc/hostname"', "absolute"),
                                           ('"."', "not a regular file"), ('"sub"', "not a regular file"),
                                           ('"sub/../../x.toml"', "outside the case folder"),
                                           ('"a\\u0000b"', "control character")])
def test_system_path_must_stay_inside_the_case_folder(case_dir, value, problem):
    (case_dir.parent / "three_area.toml").write_text((CASES / "three_area.toml").read_text())
    (case_dir / "sub").mkdir()
    err = _err(_edit(case_dir / "case2.toml", 'system = "three_area.toml"', f"system = {value}"))
    assert err.field in ("system", "<file>") and problem in err.problem, str(err)


def test_symlink_leading_outside_is_refused(case_dir, tmp_path_factory):
    outside = tmp_path_factory.mktemp("outside") / "pub.toml"
    outside.write_text((CASES / "published_case2.toml").read_text())
    (case_dir / "link.toml").symlink_to(outside)
    err = _err(_edit(case_dir / "case2.toml", 'published = "published_case2.toml"', 'published = "link.toml"'))
    assert err.field == "published" and "outside" in err.problem


def test_oversized_and_binary_input_files_are_one_line_errors(case_dir):
    p = _edit(case_dir / "case2.toml", "# ", "#" + " " * 1_000_001, 1)
    err = _err(p)
    assert err.field == "<file>" and "over the input limit" in err.problem
    (case_dir / "case2.toml").write_bytes(b"name = \"case2\"\n\xff\xfe\x00binary")
    assert "not UTF-8" in _err(case_dir / "case2.toml").problem


@pytest.mark.parametrize("old,new,field,problem", [
    ("D = 1.0\n", "D = 0.0\n", "area[1].D", "load damping"),
    ("D = 1.0\n", "D = -1.0\n", "area[1].D", "must be > 0"),
    ("beta = 1.0\n", "beta = 0.0\n", "area[1].beta", "frequency bias"),
    ("R = 0.05\n", "R = -0.05\n", "area[1].R", "droop"),
    ("T_ch = 0.3\n", "T_ch = 1e-300\n", "area[1].T_ch", "outside the accepted range"),
    ("M = 10.0\n", "M = 1e308\n", "area[1].M", "outside the accepted range"),
    ("[0.0,    0.1986, 0.2148],\n  [0.1986, 0.0,    0.1830],\n  [0.2148, 0.1830, 0.0]",
     "[0.0, 0.0, 0.0],\n  [0.0, 0.0, 0.1830],\n  [0.0, 0.1830, 0.0]", "tie_lines.T", "not interconnected"),
    ("[0.0,    0.1986, 0.2148],\n  [0.1986, 0.0,    0.1830],\n  [0.2148, 0.1830, 0.0]",
     "[0.0, 1e-300, 0.2],\n  [1e-300, 0.0, 0.1830],\n  [0.2, 0.1830, 0.0]", "tie_lines.T[1][2]", "must be 0"),
])
def test_physical_rules(case_dir, old, new, field, problem):
    err = _err(_edit(case_dir / "three_area.toml", old, new), load_system)
    assert err.field == field and problem in err.problem, str(err)


def test_one_missing_tie_line_in_a_connected_system_is_accepted(case_dir):
    # T_12 = 0 leaves area 1 - area 3 - area 2 connected: a chain, a different but meaningful system
    _edit(case_dir / "three_area.toml", "[0.0,    0.1986, 0.2148],\n  [0.1986, 0.0,",
          "[0.0,    0.0, 0.2148],\n  [0.0, 0.0,")
    assert load_system(case_dir / "three_area.toml").T[0, 1] == 0


@pytest.mark.parametrize("old,new,field,problem", [
    ("horizon = 60.0", "horizon = 1e6", "simulation", "over the limit"),
    ("dt = 0.01", "dt = 1e-4", "simulation", "limit"),
    ("dt = 0.01", "dt = 1e-9", "simulation.dt", "outside the accepted range"),
    ("horizon = 60.0", "horizon = 1e308", "simulation.horizon", "outside the accepted range"),
    ("step = 0.1\n", "step = 0.0\n", "disturbance[1].step", "zero step"),
    ("step = 0.1\n", "step = 1e-300\n", "disturbance[1].step", "must lie in"),
    ("\ngamma = 1.0", "\ngamma = 1e308", "synthesis.gamma", "outside the accepted range"),
])
def test_bounds_on_work_and_magnitudes(case_dir, old, new, field, problem):
    err = _err(_edit(case_dir / "case2.toml", old, new))
    assert err.field == field and problem in err.problem, str(err)


def test_work_bound_line_gives_estimate_and_limit(case_dir):
    err = _err(_edit(case_dir / "case2.toml", "dt = 0.01", "dt = 1e-4"))
    assert re.search(r"archive estimated at [\d.e+]+ MB .* over the limit of 1000 MB", err.problem), err.problem


def test_too_many_load_steps(case_dir):
    p = case_dir / "case2.toml"
    p.write_text(p.read_text() + "".join("\n[[disturbance]]\ntime = 59.0\narea = 1\nstep = 0.01\n"
                                         for _ in range(MAX_LOAD_STEPS)))
    err = _err(p)
    assert err.field == "disturbance" and f"over the limit of {MAX_LOAD_STEPS}" in err.problem


def test_comments_do_not_change_the_parsed_fields(case_dir):
    before = load_case(case_dir / "case2.toml").fields
    _edit(case_dir / "three_area.toml", "# Units", "# units (edited)")
    _edit(case_dir / "case2.toml", "\n[simulation]", "\n# a new comment\n[simulation]")
    assert load_case(case_dir / "case2.toml").fields == before
    _edit(case_dir / "case2.toml", "step = 0.1\n", "step = 0.11\n")
    after = load_case(case_dir / "case2.toml").fields
    assert {k for k in before if before[k] != after[k]} == {"disturbance"}
