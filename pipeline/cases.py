"""Case and system files (TOML) in ``paper_cases/``: loading and validation.

Everything a stage needs from the paper's printed data is read here, checked
here, and handed on as plain dataclasses of numpy arrays. A rule that fails
raises :class:`~pipeline.errors.InputError` naming the file, the field and the
problem; nothing downstream re-checks the input.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError

AREA_KEYS = ("T_ch", "T_g", "R", "D", "M", "beta")
#: Per-area parameters that are time constants or divisors and so must be > 0.
POSITIVE_KEYS = ("T_ch", "T_g", "R", "M")
GAIN_MATRICES = ("K", "N", "G", "H", "L")
#: Formulation variants known to the synthesis stage (see pipeline.lmi).
FORMULATIONS = ("as_printed", "interactions_as_uncertainty", "decoupled")
OUTPUT_CHOICES = ("identity", "frequency", "zero")
#: Design objectives of the synthesis (see pipeline.lmi.build): feasp's min-t or a margin feasibility problem.
OBJECTIVES = ("min_gain", "min_t", "feasibility")


@dataclass(frozen=True)
class Area:
    """One control area of Table 1 (units as in the system file)."""

    name: str
    T_ch: float
    T_g: float
    R: float
    D: float
    M: float
    beta: float


@dataclass(frozen=True)
class System:
    """An N-area system: areas and the symmetric tie-line table T_ij (pu/rad)."""

    name: str
    areas: tuple[Area, ...]
    T: np.ndarray
    path: Path | None = None

    @property
    def n_areas(self) -> int:
        return len(self.areas)


@dataclass(frozen=True)
class Strip:
    """Vertical strip a < Re(lambda) < b (1/s)."""

    a: float
    b: float


@dataclass(frozen=True)
class Disturbance:
    """A step increment of area ``area``'s load deviation d_i (pu) at ``time`` (s).

    ``area`` is zero-based here; case files number areas from 1 like the paper.
    """

    time: float
    area: int
    step: float


@dataclass(frozen=True)
class PrintedGains:
    """Published gains of one area: values and half a unit of the last printed digit."""

    values: dict[str, np.ndarray]
    precision: dict[str, np.ndarray]


@dataclass(frozen=True)
class Case:
    name: str
    path: Path
    system: System
    theorem: int
    gamma: float
    eps1: float
    eps2: float
    control_strip: Strip | None
    observer_strip: Strip | None
    horizon: float
    dt: float
    disturbances: tuple[Disturbance, ...]
    published: tuple[PrintedGains, ...] | None
    synthesis: dict = field(default_factory=dict)
    input_files: tuple[Path, ...] = ()


# --------------------------------------------------------------------------- helpers

def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(path, "<file>", "no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, "<toml>", f"not valid TOML ({err})") from None


def _no_unknown(path, table: dict, allowed, where: str) -> None:
    extra = sorted(set(table) - set(allowed))
    if extra:
        prefix = f"{where}." if where else ""
        raise InputError(path, prefix + extra[0], f"unknown key (allowed: {', '.join(allowed)})")


def _require(path, table: dict, key: str, where: str):
    if key not in table:
        raise InputError(path, f"{where}{key}", "missing")
    return table[key]


def _number(path, value, fld: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(path, fld, f"must be a number, got {type(value).__name__} {value!r}")
    if not math.isfinite(value):
        raise InputError(path, fld, f"must be finite, got {value!r}")
    return float(value)


def _positive(path, value, fld: str) -> float:
    v = _number(path, value, fld)
    if v <= 0:
        raise InputError(path, fld, f"must be > 0, got {v:g}")
    return v


def _string(path, value, fld: str) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(path, fld, f"must be a non-empty string, got {value!r}")
    return value


# --------------------------------------------------------------------------- system

def load_system(path: str | Path) -> System:
    """Read and validate a system file (Table 1 format)."""
    path = Path(path)
    data = _read_toml(path)
    _no_unknown(path, data, ("name", "area", "tie_lines"), "")
    name = _string(path, _require(path, data, "name", ""), "name")
    raw_areas = _require(path, data, "area", "")
    if not isinstance(raw_areas, list) or not raw_areas or not all(isinstance(a, dict) for a in raw_areas):
        raise InputError(path, "area", "must be a non-empty array of tables ([[area]])")
    if len(raw_areas) < 2:
        raise InputError(path, "area", f"an interconnected system needs at least 2 areas, got {len(raw_areas)}")
    areas = []
    for k, ra in enumerate(raw_areas):
        where = f"area[{k + 1}]."
        _no_unknown(path, ra, ("name",) + AREA_KEYS, where.rstrip("."))
        vals = {}
        for key in AREA_KEYS:
            v = _require(path, ra, key, where)
            vals[key] = _positive(path, v, where + key) if key in POSITIVE_KEYS else _number(path, v, where + key)
        areas.append(Area(name=_string(path, ra.get("name", f"area{k + 1}"), where + "name"), **vals))
    ties = _require(path, data, "tie_lines", "")
    if not isinstance(ties, dict):
        raise InputError(path, "tie_lines", "must be a table with key T")
    _no_unknown(path, ties, ("T",), "tie_lines")
    T = _matrix(path, _require(path, ties, "T", "tie_lines."), "tie_lines.T")
    n = len(areas)
    if T.shape != (n, n):
        raise InputError(path, "tie_lines.T", f"must be {n}x{n} (one row per area), got {T.shape[0]}x{T.shape[1]}")
    if np.any(np.diag(T) != 0):
        raise InputError(path, "tie_lines.T", "diagonal must be 0 (no tie line from an area to itself)")
    if np.any(T < 0):
        i, j = np.argwhere(T < 0)[0]
        raise InputError(path, f"tie_lines.T[{i + 1}][{j + 1}]", f"must be >= 0, got {T[i, j]:g}")
    if not np.array_equal(T, T.T):
        i, j = np.argwhere(T != T.T)[0]
        raise InputError(path, f"tie_lines.T[{i + 1}][{j + 1}]",
                         f"table must be symmetric (T_ij = T_ji), got {T[i, j]:g} vs {T[j, i]:g}")
    return System(name=name, areas=tuple(areas), T=T, path=path)


def _matrix(path, value, fld: str) -> np.ndarray:
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise InputError(path, fld, "must be a non-empty array of rows")
    widths = {len(r) for r in value}
    if len(widths) != 1:
        raise InputError(path, fld, f"rows have different lengths {sorted(widths)}")
    return np.array([[_number(path, x, f"{fld}[{i + 1}][{j + 1}]") for j, x in enumerate(r)]
                     for i, r in enumerate(value)], dtype=float)


# --------------------------------------------------------------------------- published gains

def _printed(path, s, fld: str) -> tuple[float, float]:
    """A printed number string -> (value, half a unit in its last digit)."""
    if not isinstance(s, str):
        raise InputError(path, fld, f"must be the printed number as a string, got {s!r}")
    try:
        v = float(s)
    except ValueError:
        raise InputError(path, fld, f"not a number: {s!r}") from None
    if not math.isfinite(v):
        raise InputError(path, fld, f"must be finite, got {s!r}")
    decimals = len(s.split(".")[1]) if "." in s else 0
    return v, 0.5 * 10.0 ** (-decimals)


def load_published(path: str | Path, n_areas: int, n_states: int = 5, n_inputs: int = 1,
                   n_outputs: int = 3) -> tuple[PrintedGains, ...]:
    """Read the published gains K, N (= Phi), G, H, L of every area."""
    path = Path(path)
    data = _read_toml(path)
    expected = [f"area{i + 1}" for i in range(n_areas)]
    _no_unknown(path, data, expected, "")
    shapes = {"K": (n_inputs, n_states), "N": (n_states, n_states), "G": (n_states, n_inputs),
              "H": (n_states, n_outputs), "L": (n_states, n_outputs)}
    out = []
    for area in expected:
        table = _require(path, data, area, "")
        allowed = list(GAIN_MATRICES) + [f"{m}_scale" for m in GAIN_MATRICES]
        _no_unknown(path, table, allowed, area)
        values, prec = {}, {}
        for m in GAIN_MATRICES:
            fld = f"{area}.{m}"
            rows = _require(path, table, m, f"{area}.")
            scale = _positive(path, table.get(f"{m}_scale", 1.0), f"{area}.{m}_scale")
            if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
                raise InputError(path, fld, "must be an array of rows of printed numbers")
            parsed = [[_printed(path, x, f"{fld}[{i + 1}][{j + 1}]") for j, x in enumerate(r)]
                      for i, r in enumerate(rows)]
            widths = {len(r) for r in parsed}
            shape = (len(parsed), widths.pop()) if len(widths) == 1 else None
            if shape != shapes[m]:
                raise InputError(path, fld, f"must be {shapes[m][0]}x{shapes[m][1]}, got rows of lengths "
                                            f"{[len(r) for r in parsed]}")
            values[m] = scale * np.array([[v for v, _ in r] for r in parsed])
            prec[m] = scale * np.array([[p for _, p in r] for r in parsed])
        out.append(PrintedGains(values=values, precision=prec))
    return tuple(out)


# --------------------------------------------------------------------------- case

CASE_KEYS = ("name", "system", "published", "theorem", "synthesis", "regions", "simulation", "disturbance")
SYNTHESIS_KEYS = ("gamma", "eps1", "eps2", "formulation", "Cx", "Ce", "objective")


def _strip(path, value, fld: str) -> Strip:
    if not isinstance(value, dict):
        raise InputError(path, fld, "must be a table {a = ..., b = ...}")
    _no_unknown(path, value, ("a", "b"), fld)
    a = _number(path, _require(path, value, "a", fld + "."), fld + ".a")
    b = _number(path, _require(path, value, "b", fld + "."), fld + ".b")
    if not a < b:
        raise InputError(path, fld, f"strip needs a < b, got a={a:g}, b={b:g}")
    if not b < 0:
        raise InputError(path, fld + ".b", f"strip must lie in the left half-plane (b < 0), got b={b:g}")
    return Strip(a, b)


def _output_choice(path, value, fld: str, n: int):
    """C_x / C_e: a named choice or an explicit n x n matrix (the paper never gives them)."""
    if isinstance(value, str):
        if value not in OUTPUT_CHOICES:
            raise InputError(path, fld, f"unknown choice {value!r} (allowed: {', '.join(OUTPUT_CHOICES)} or a matrix)")
        return value
    m = _matrix(path, value, fld)
    if m.shape[1] != n:
        raise InputError(path, fld, f"must have {n} columns (one per state), got {m.shape[1]}")
    return m


def load_case(path: str | Path) -> Case:
    """Read and validate a case file and the system and published-gain files it names."""
    path = Path(path)
    data = _read_toml(path)
    _no_unknown(path, data, CASE_KEYS, "")
    name = _string(path, _require(path, data, "name", ""), "name")
    sys_rel = _string(path, _require(path, data, "system", ""), "system")
    system = load_system(path.parent / sys_rel)
    theorem = _require(path, data, "theorem", "")
    if theorem not in (2, 3) or isinstance(theorem, bool):
        raise InputError(path, "theorem", f"must be 2 (Case 1) or 3 (Case 2), got {theorem!r}")

    syn = _require(path, data, "synthesis", "")
    if not isinstance(syn, dict):
        raise InputError(path, "synthesis", "must be a table")
    _no_unknown(path, syn, SYNTHESIS_KEYS, "synthesis")
    gamma = _positive(path, _require(path, syn, "gamma", "synthesis."), "synthesis.gamma")
    eps1 = _positive(path, _require(path, syn, "eps1", "synthesis."), "synthesis.eps1")
    eps2 = _positive(path, _require(path, syn, "eps2", "synthesis."), "synthesis.eps2")
    n = 5 * system.n_areas
    synthesis = {}
    if "formulation" in syn:
        f = _string(path, syn["formulation"], "synthesis.formulation")
        if f not in FORMULATIONS:
            raise InputError(path, "synthesis.formulation", f"unknown formulation {f!r} (allowed: {', '.join(FORMULATIONS)})")
        synthesis["formulation"] = f
    if "objective" in syn:
        o = _string(path, syn["objective"], "synthesis.objective")
        if o not in OBJECTIVES:
            raise InputError(path, "synthesis.objective", f"unknown objective {o!r} (allowed: {', '.join(OBJECTIVES)})")
        synthesis["objective"] = o
    for key in ("Cx", "Ce"):
        if key in syn:
            synthesis[key] = _output_choice(path, syn[key], f"synthesis.{key}", n)
    # a missing C_x / C_e is the identity (n rows), as in pipeline.lmi
    rows = {k: (synthesis[k].shape[0] if k in synthesis and not isinstance(synthesis[k], str) else n)
            for k in ("Cx", "Ce")}
    if len(set(rows.values())) > 1:
        raise InputError(path, "synthesis.Ce", f"C_x and C_e must have the same number of rows (z_c = C_x x + C_e e), "
                                               f"got {rows['Cx']} and {rows['Ce']}")

    regions = data.get("regions")
    control = observer = None
    if regions is not None:
        if not isinstance(regions, dict):
            raise InputError(path, "regions", "must be a table")
        _no_unknown(path, regions, ("control", "observer"), "regions")
        if "control" in regions:
            control = _strip(path, regions["control"], "regions.control")
        if "observer" in regions:
            observer = _strip(path, regions["observer"], "regions.observer")
    if theorem == 3 and (control is None or observer is None):
        raise InputError(path, "regions", "Theorem 3 needs both regions.control and regions.observer strips")
    if theorem == 2 and regions:
        raise InputError(path, "regions", "Theorem 2 has no eigenvalue regions; use theorem = 3")

    sim = _require(path, data, "simulation", "")
    if not isinstance(sim, dict):
        raise InputError(path, "simulation", "must be a table")
    _no_unknown(path, sim, ("horizon", "dt"), "simulation")
    horizon = _positive(path, _require(path, sim, "horizon", "simulation."), "simulation.horizon")
    dt = _positive(path, _require(path, sim, "dt", "simulation."), "simulation.dt")
    if dt >= horizon:
        raise InputError(path, "simulation.dt", f"must be smaller than the horizon {horizon:g} s, got {dt:g}")
    steps = horizon / dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise InputError(path, "simulation.dt", f"must divide the horizon {horizon:g} s into whole steps, got {dt:g}")

    raw = _require(path, data, "disturbance", "")
    if not isinstance(raw, list) or not raw or not all(isinstance(d, dict) for d in raw):
        raise InputError(path, "disturbance", "must be a non-empty array of tables ([[disturbance]])")
    dists = []
    for k, d in enumerate(raw):
        where = f"disturbance[{k + 1}]"
        _no_unknown(path, d, ("time", "area", "step"), where)
        t = _number(path, _require(path, d, "time", where + "."), where + ".time")
        if not 0.0 <= t < horizon:
            raise InputError(path, where + ".time", f"must lie in [0, horizon={horizon:g}) s, got {t:g}")
        area = _require(path, d, "area", where + ".")
        if isinstance(area, bool) or not isinstance(area, int):
            raise InputError(path, where + ".area", f"must be an integer area number, got {area!r}")
        if not 1 <= area <= system.n_areas:
            raise InputError(path, where + ".area", f"no such area {area} (system has areas 1..{system.n_areas})")
        step = _number(path, _require(path, d, "step", where + "."), where + ".step")
        dists.append(Disturbance(time=t, area=area - 1, step=step))
    times = [d.time for d in dists]
    if times != sorted(times):
        raise InputError(path, "disturbance", "events must be listed in time order")

    files = [path, system.path]
    published = None
    if "published" in data:
        pub_path = path.parent / _string(path, data["published"], "published")
        published = load_published(pub_path, system.n_areas)
        files.append(pub_path)
    return Case(name=name, path=path, system=system, theorem=theorem, gamma=gamma, eps1=eps1, eps2=eps2,
                control_strip=control, observer_strip=observer, horizon=horizon, dt=dt,
                disturbances=tuple(dists), published=published, synthesis=synthesis,
                input_files=tuple(files))


def load_any(path: str | Path):
    """Validate a case, system or published-gains file, telling which it is by its keys."""
    path = Path(path)
    data = _read_toml(path)
    if "area" in data and "tie_lines" in data:
        return load_system(path)
    if "theorem" in data or "simulation" in data:
        return load_case(path)
    if any(k.startswith("area") for k in data):
        return load_published(path, n_areas=len(data))
    raise InputError(path, "<file>", "neither a case file (theorem, simulation, ...), a system file "
                                     "(area, tie_lines) nor a published-gains file (area1, area2, ...)")
