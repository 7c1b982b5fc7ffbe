"""Case and system files (TOML) in ``paper_cases/``: loading and validation.

Everything a stage needs from the paper's printed data is read here, checked
here, and handed on as plain dataclasses of numpy arrays. A rule that fails
raises :class:`~pipeline.infra.errors.InputError` naming the file, the field and the
problem; nothing downstream re-checks the input.

Rules beyond types and shapes (each has a test in ``tests/paper/test_cases.py``):

- **Names.** A case ``name`` matches ``NAME_RE`` (it names the output folder
  ``artifacts/<name>/`` and appears in figure titles, so no path separators,
  dots, NUL or ``$``), is not one of ``RESERVED_NAMES`` and is unique among the
  ``case*.toml`` files of its folder.
- **Confinement.** ``system`` and ``published`` are relative paths that
  resolve (symlinks followed) to a regular file inside the case file's folder
  (``paper_cases/``): these files are attached verbatim to the archive.
- **Input size.** No input file is over ``MAX_INPUT_BYTES``.
- **Physics** (reject, never warn: a warning would let a meaningless model
  produce verdicts). Per area, every parameter lies in ``AREA_RANGES``: R, D,
  beta, M, T_ch, T_g must be > 0 (R <= 0 or beta <= 0 flips the sign of a
  feedback loop; D <= 0 removes or inverts load damping; a time constant <= 0
  is not a first-order lag), and inside a range that covers any real LFC study
  with margin, so values like 1e-300 or 1e308 never reach a solver. Tie-line
  coefficients are 0 (no line) or in ``TIE_RANGE``, and the tie-line graph must
  be connected: a zero row, or two groups of areas with no line between them,
  is not an interconnected system. Load steps are non-zero and
  ``MIN_STEP <= |step| <= MAX_STEP`` pu.
- **Printed gains** are strings of the printed digits (``PRINTED_RE``); each entry, half a unit of its
  last digit (its rounding bound) and their products with the matrix's ``*_scale`` are finite doubles
  ("0e400", "1e400" or "1e308" x 1000 are refused, never an OverflowError or a RuntimeWarning), and the
  scaled entry and its bound are at most ``GAIN_MAX`` (tests/test_hostile_files.py).
- **Bounds on work**, checked at load time so nothing runs first:
  ``work_estimate`` gives the samples per curve, samples x states x designs of
  the simulation and the estimated archive size; over ``MAX_SIM_VALUES`` or
  ``MAX_ARCHIVE_BYTES`` is refused with the estimate and the limit. At most
  ``MAX_LOAD_STEPS`` load steps and ``MAX_AREAS`` areas.
"""
from __future__ import annotations

import json
import math
import re
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..infra.errors import InputError

AREA_KEYS = ("T_ch", "T_g", "R", "D", "M", "beta")
#: Per-area parameters that must be > 0 (all of them: see _AREA_WHY).
POSITIVE_KEYS = AREA_KEYS
GAIN_MATRICES = ("K", "N", "G", "H", "L")
#: Formulation variants known to the synthesis stage: the LMIs of Theorems 2/3 and their simplified
#: variants (pipeline.lmi.variants), and ``keeps_delta_a``, the integrated design certified on the true loop
#: (pipeline.synthesis.sound). ``simplified`` names the variant of the paper's LMIs that the studies of those LMIs
#: (formulation sweep, feasible set, sensitivity) use when the design is keeps_delta_a.
LMI_VARIANTS = ("as_printed", "interactions_as_uncertainty", "decoupled")
FORMULATIONS = LMI_VARIANTS + ("keeps_delta_a",)
OUTPUT_CHOICES = ("identity", "frequency", "zero")
#: Design objectives of the synthesis (see pipeline.lmi.conic.build): feasp's min-t or a margin feasibility problem.
OBJECTIVES = ("min_gain", "min_t", "feasibility")

#: A case name: it becomes a folder name under the output folder.
NAME_RE = re.compile(r"[a-z0-9][a-z0-9_-]{0,39}")
#: A system or area name: a label in tables, figures and the report (no path characters, no mathtext `$`).
LABEL_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9 _-]{0,39}")
#: Names that collide with the committed reference set or with top-level artifacts of the output folder.
RESERVED_NAMES = frozenset({"reference", "report", "claims", "manifest", "data", "figures", "studies"})
MAX_INPUT_BYTES = 1_000_000
MAX_AREAS = 100
MAX_LOAD_STEPS = 100
#: Per-area parameter ranges, inclusive (units as in Table 1: s, Hz/pu, pu/Hz, pu s, pu/Hz).
AREA_RANGES = {"T_ch": (1e-3, 100.0), "T_g": (1e-3, 100.0), "R": (1e-4, 100.0), "D": (1e-4, 1e3),
               "M": (1e-2, 1e4), "beta": (1e-4, 1e4)}
#: A tie-line synchronising coefficient T_ij (pu/rad) is 0 or inside this range.
TIE_RANGE = (1e-6, 1e3)
MIN_STEP, MAX_STEP = 1e-6, 10.0                     # pu
HORIZON_MAX = 1e6                                   # s
DT_MIN = 1e-6                                       # s
SYNTHESIS_RANGES = {"gamma": (1e-6, 1e6), "eps1": (1e-12, 1e6), "eps2": (1e-12, 1e6)}
STRIP_MAX = 1e6                                     # |a|, |b| in 1/s
GAIN_MAX = 1e12                                     # |printed gain entry x scale|, and its rounding bound
MATRIX_MAX = 1e6                                    # |entry| of an explicit C_x / C_e
#: Largest integer literal that has a float (TOML integers are unbounded; Python's float() overflows).
FLOAT_INT_MAX = int(1.7976931348623157e308)
#: Deepest nesting of arrays and tables in an input file (the deepest valid one, a matrix, has 3).
MAX_DEPTH = 16
#: Samples a load step's response needs after it for its metrics (peak, 2 % settling, ITAE, ISE).
MIN_WINDOW_SAMPLES = 10
#: A printed number: digits, one optional point, an optional exponent (no "_", no "inf"/"nan", no hex).
PRINTED_RE = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
#: Work bounds: samples x states x designs of one case's simulation, and its archive.
MAX_SIM_VALUES = 10 ** 8                            # 0.8 GB of float64
MAX_ARCHIVE_BYTES = 1_000_000_000
#: Designs simulated per case (published, integrated, separated: pipeline.simulation.simulate) and states per area
#: (5 states x_i and 5 estimation errors e_i) of the composite loop, Eq. (14).
DESIGNS_PER_CASE = 3
STATES_PER_AREA = 10
#: Measured archive bytes per message (case 1: 11.8 MB for 54009 messages, 218 B), rounded up.
ARCHIVE_BYTES_PER_MESSAGE = 250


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
    #: Canonical text (sorted JSON of the parsed TOML) of every top-level case field, for stage cache
    #: keys: ``system`` and ``published`` carry the parsed content of the file they name, so comments
    #: and formatting never change a key. A field the file omits is ``"absent"``.
    fields: dict = field(default_factory=dict, compare=False, repr=False)


# --------------------------------------------------------------------------- helpers

def _read_toml(path: Path) -> dict:
    """Parse one input file; a missing, oversized, binary or malformed file is an InputError.

    Permission and I/O errors stay ``OSError`` (environment, exit 4).
    """
    try:
        st = path.stat()
    except FileNotFoundError:
        raise InputError(path, "<file>", "no such file") from None
    except ValueError as err:                       # e.g. an embedded NUL byte in the path
        raise InputError(repr(str(path)), "<file>", f"not a usable path ({err})") from None
    if not path.is_file():
        raise InputError(path, "<file>", "not a regular file")
    if st.st_size > MAX_INPUT_BYTES:
        raise InputError(path, "<file>", f"{st.st_size} bytes, over the input limit of {MAX_INPUT_BYTES} bytes")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(path, "<file>", f"not UTF-8 text (byte {err.start}: {raw[err.start:err.start + 1]!r})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(path, "<toml>", f"not valid TOML ({err})") from None
    except RecursionError:
        raise InputError(path, "<toml>", f"arrays or tables nested too deeply (at most {MAX_DEPTH} levels)") from None
    _check_depth(path, data)
    return data


def _check_depth(path: Path, data) -> None:
    """No value nested deeper than ``MAX_DEPTH`` (iterative: a deep value must not exhaust the stack
    of a later recursive reader, such as the canonical JSON of the stage keys)."""
    todo = [(data, 0, "")]
    while todo:
        v, depth, where = todo.pop()
        if depth > MAX_DEPTH:
            raise InputError(path, where or "<toml>", f"nested {depth} levels deep, over the limit of {MAX_DEPTH}")
        if isinstance(v, dict):
            todo.extend((x, depth + 1, f"{where}.{k}" if where else str(k)) for k, x in v.items())
        elif isinstance(v, list):
            todo.extend((x, depth + 1, where) for x in v)


def _inside(path: Path, rel: str, fld: str) -> Path:
    """The file ``rel`` names, relative to ``path``'s folder, which it must not leave."""
    if "\x00" in rel or any(ord(c) < 32 for c in rel):
        raise InputError(path, fld, f"control character in path {rel!r}")
    if Path(rel).is_absolute():
        raise InputError(path, fld, f"must be a path relative to {path.parent.name}/, got absolute {rel!r}")
    root = path.parent.resolve()
    target = (path.parent / rel).resolve()
    if target.is_dir():
        raise InputError(path, fld, f"{rel!r} is a folder: not a regular file")
    if root not in target.parents:
        raise InputError(path, fld, f"{rel!r} resolves to {target}, outside the case folder {root}")
    return path.parent / rel


def first_step_window(case: "Case") -> dict:
    """The first load step and the window it owns: {time (s), d (pu per area), end (s), dt (s),
    to_horizon}.

    ``end`` is the next event's time, else the horizon (``to_horizon``: no next event). The studies that judge the response to the
    first step only (``studies.robustness``) read nothing else of the schedule, so this is also
    their cache key's share of the case file (``stages.DERIVED``).
    """
    times = sorted({x.time for x in case.disturbances})
    d = [0.0] * case.system.n_areas
    for x in case.disturbances:
        if x.time == times[0]:
            d[x.area] += x.step
    return {"time": times[0], "d": d, "end": times[1] if len(times) > 1 else case.horizon, "dt": case.dt,
            "to_horizon": len(times) == 1}


def canonical_json(value) -> str:
    """One text per parsed value (sorted keys, no spaces): what a stage key hashes."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def _in_range(path, value, fld: str, lo: float, hi: float, why: str = "") -> float:
    v = _number(path, value, fld)
    if not lo <= v <= hi:
        extra = f": {why}" if why else ""
        raise InputError(path, fld, f"{v:g} is outside the accepted range [{lo:g}, {hi:g}]{extra}")
    return v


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
        raise InputError(path, fld, f"must be a number, got {type(value).__name__} {_short(value)}")
    if isinstance(value, int) and not -FLOAT_INT_MAX <= value <= FLOAT_INT_MAX:
        # TOML integers have no size limit; over ~1.8e308 there is no float for them at all
        raise InputError(path, fld, f"integer of {len(str(abs(value)))} digits is too large for a number "
                                    f"(largest {FLOAT_INT_MAX:.3g})")
    if not math.isfinite(value):
        raise InputError(path, fld, f"must be finite, got {value!r}")
    return float(value)


def _short(value, limit: int = 60) -> str:
    """``repr`` of a value cut to ``limit`` characters (a huge or deep value stays one short line)."""
    try:
        text = repr(value)
    except (RecursionError, ValueError):
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit] + "..."


def _positive(path, value, fld: str) -> float:
    v = _number(path, value, fld)
    if v <= 0:
        raise InputError(path, fld, f"must be > 0, got {v:g}")
    return v


def _label(path, value, fld: str) -> str:
    v = _string(path, value, fld)
    if not LABEL_RE.fullmatch(v):
        raise InputError(path, fld, f"{v!r} must match {LABEL_RE.pattern}")
    return v


def _string(path, value, fld: str) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(path, fld, f"must be a non-empty string, got {value!r}")
    return value


# --------------------------------------------------------------------------- system

def load_system(path: str | Path) -> System:
    """Read and validate a system file (Table 1 format)."""
    return _load_system(Path(path))[0]


#: Why each per-area parameter must be positive (the rule of AREA_RANGES' lower bound).
_AREA_WHY = {"R": "droop R <= 0 reverses (or divides by zero in) the governor feedback -1/R",
             "D": "load damping D <= 0 leaves the frequency undamped or unstable",
             "beta": "frequency bias beta <= 0 reverses the ACE frequency feedback",
             "M": "inertia M <= 0 is not a mass", "T_ch": "a time constant must be > 0",
             "T_g": "a time constant must be > 0"}


def _load_system(path: Path) -> tuple[System, dict]:
    data = _read_toml(path)
    _no_unknown(path, data, ("name", "area", "tie_lines"), "")
    name = _label(path, _require(path, data, "name", ""), "name")
    raw_areas = _require(path, data, "area", "")
    if not isinstance(raw_areas, list) or not raw_areas or not all(isinstance(a, dict) for a in raw_areas):
        raise InputError(path, "area", "must be a non-empty array of tables ([[area]])")
    if len(raw_areas) < 2:
        raise InputError(path, "area", f"an interconnected system needs at least 2 areas, got {len(raw_areas)}")
    if len(raw_areas) > MAX_AREAS:
        raise InputError(path, "area", f"{len(raw_areas)} areas, over the limit of {MAX_AREAS}")
    areas = []
    for k, ra in enumerate(raw_areas):
        where = f"area[{k + 1}]."
        _no_unknown(path, ra, ("name",) + AREA_KEYS, where.rstrip("."))
        vals = {}
        for key in AREA_KEYS:
            v = _number(path, _require(path, ra, key, where), where + key)
            if v <= 0:
                raise InputError(path, where + key, f"must be > 0, got {v:g} ({_AREA_WHY[key]})")
            vals[key] = _in_range(path, v, where + key, *AREA_RANGES[key])
        areas.append(Area(name=_label(path, ra.get("name", f"area{k + 1}"), where + "name"), **vals))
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
    bad = (T != 0) & ((T < TIE_RANGE[0]) | (T > TIE_RANGE[1]))
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(path, f"tie_lines.T[{i + 1}][{j + 1}]",
                         f"must be 0 (no line) or in [{TIE_RANGE[0]:g}, {TIE_RANGE[1]:g}] pu/rad, got {T[i, j]:g}")
    reached = _connected_from_first(T)
    if len(reached) < n:
        lone = [a + 1 for a in range(n) if a not in reached]
        raise InputError(path, "tie_lines.T", f"areas {lone} have no tie-line path to area 1: the system is not "
                                              f"interconnected (a zero row or a split into islands)")
    return System(name=name, areas=tuple(areas), T=T, path=path), data


def _connected_from_first(T: np.ndarray) -> set[int]:
    seen, todo = {0}, [0]
    while todo:
        i = todo.pop()
        for j in np.flatnonzero(T[i] > 0):
            if int(j) not in seen:
                seen.add(int(j))
                todo.append(int(j))
    return seen


def _matrix(path, value, fld: str) -> np.ndarray:
    if not isinstance(value, list) or not value or not all(isinstance(r, list) for r in value):
        raise InputError(path, fld, "must be a non-empty array of rows")
    widths = {len(r) for r in value}
    if len(widths) != 1:
        raise InputError(path, fld, f"rows have different lengths {sorted(widths)}")
    if 0 in widths:
        raise InputError(path, fld, "rows must not be empty")
    if len(value) * widths.pop() > 10 ** 6:
        raise InputError(path, fld, "more than 10^6 entries")
    return np.array([[_number(path, x, f"{fld}[{i + 1}][{j + 1}]") for j, x in enumerate(r)]
                     for i, r in enumerate(value)], dtype=float)


# --------------------------------------------------------------------------- published gains

def _printed(path, s, fld: str) -> tuple[float, float]:
    """A printed number string -> (value, half a unit in its last digit)."""
    if not isinstance(s, str):
        raise InputError(path, fld, f"must be the printed number as a string, got {_short(s)}")
    if len(s) > 40:
        raise InputError(path, fld, f"{len(s)} characters: not a printed number")
    # float() alone would take "13_9.45_04" (Python's digit separators), " 1", "inf" and "nan"
    if not PRINTED_RE.fullmatch(s):
        raise InputError(path, fld, f"not a number: {s!r} (a printed number is digits, an optional point and an optional exponent)")
    v = float(s)
    if not math.isfinite(v):                        # the pattern has no inf/nan: an exponent past 1.8e308
        raise InputError(path, fld, f"{s!r} is not a finite number (it overflows a double, largest "
                                    f"{sys.float_info.max:.4g})")
    mant, _, exp = s.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    # half a unit in the last printed digit, exponent included: "-2.004e2" is known to +-0.0005e2
    e = int(exp or 0) - decimals
    try:
        return v, 0.5 * 10.0 ** e
    except OverflowError:                           # "0e400": the value is 0, its last digit is worth 1e400
        raise InputError(path, fld, f"the rounding bound of {s!r} (half a unit of its last printed digit, "
                                    f"0.5e{e}) overflows: not a finite number") from None


def _scaled(path, printed: str, v: float, p: float, scale: float, scale_key: str | None, fld: str) -> None:
    """The entry ``printed`` (value ``v``, rounding bound ``p``) times its matrix's scale: both
    products must be finite doubles, checked in Python floats (an overflow is ``inf`` there, never a
    RuntimeWarning as in numpy) before the arrays are formed."""
    by = f" x {scale_key} {scale:g}" if scale_key else ""
    if not math.isfinite(scale * v):
        raise InputError(path, fld, f"{printed!r}{by} overflows: not a finite number (accepted magnitude "
                                    f"{GAIN_MAX:g})")
    if not math.isfinite(scale * p):
        raise InputError(path, fld, f"the rounding bound of {printed!r} (half a unit of its last printed digit, "
                                    f"{p:g}){by} overflows: not a finite number")


def load_published(path: str | Path, n_areas: int, n_states: int = 5, n_inputs: int = 1,
                   n_outputs: int = 3) -> tuple[PrintedGains, ...]:
    """Read the published gains K, N (= Phi), G, H, L of every area."""
    return _load_published(Path(path), n_areas, n_states, n_inputs, n_outputs)[0]


def _load_published(path: Path, n_areas: int, n_states: int = 5, n_inputs: int = 1,
                    n_outputs: int = 3) -> tuple[tuple[PrintedGains, ...], dict]:
    data = _read_toml(path)
    if not 1 <= n_areas <= MAX_AREAS:
        raise InputError(path, "<file>", f"{n_areas} area tables; expected 1 to {MAX_AREAS}")
    expected = [f"area{i + 1}" for i in range(n_areas)]
    _no_unknown(path, data, expected, "")
    shapes = {"K": (n_inputs, n_states), "N": (n_states, n_states), "G": (n_states, n_inputs),
              "H": (n_states, n_outputs), "L": (n_states, n_outputs)}
    out = []
    for area in expected:
        table = _require(path, data, area, "")
        if not isinstance(table, dict):
            raise InputError(path, area, f"must be a table [{area}], got {type(table).__name__}")
        allowed = list(GAIN_MATRICES) + [f"{m}_scale" for m in GAIN_MATRICES]
        _no_unknown(path, table, allowed, area)
        values, prec = {}, {}
        for m in GAIN_MATRICES:
            fld = f"{area}.{m}"
            rows = _require(path, table, m, f"{area}.")
            scale = _in_range(path, table.get(f"{m}_scale", 1.0), f"{area}.{m}_scale", 1e-12, 1e12)
            if not isinstance(rows, list) or not all(isinstance(r, list) for r in rows):
                raise InputError(path, fld, "must be an array of rows of printed numbers")
            parsed = [[_printed(path, x, f"{fld}[{i + 1}][{j + 1}]") for j, x in enumerate(r)]
                      for i, r in enumerate(rows)]
            widths = {len(r) for r in parsed}
            shape = (len(parsed), widths.pop()) if len(widths) == 1 else None
            if shape != shapes[m]:
                raise InputError(path, fld, f"must be {shapes[m][0]}x{shapes[m][1]}, got rows of lengths "
                                            f"{[len(r) for r in parsed]}")
            scale_key = f"{m}_scale" if f"{m}_scale" in table else None
            for i, r in enumerate(parsed):
                for j, (v, p) in enumerate(r):
                    _scaled(path, rows[i][j], v, p, scale, scale_key, f"{fld}[{i + 1}][{j + 1}]")
            values[m] = scale * np.array([[v for v, _ in r] for r in parsed])
            prec[m] = scale * np.array([[p for _, p in r] for r in parsed])
            if np.abs(values[m]).max() > GAIN_MAX:
                i, j = np.unravel_index(np.argmax(np.abs(values[m])), values[m].shape)
                raise InputError(path, f"{fld}[{i + 1}][{j + 1}]",
                                 f"|{values[m][i, j]:g}| is over the accepted magnitude {GAIN_MAX:g}")
            if prec[m].max() > GAIN_MAX:
                # "0e13" is a gain known to +-5e12 only: it may be as large as an entry refused above (and
                # the bound enters the products of pipeline.model.observer.condition_tolerances)
                i, j = np.unravel_index(np.argmax(prec[m]), prec[m].shape)
                by = f" x {scale_key} {scale:g}" if scale_key else ""
                raise InputError(path, f"{fld}[{i + 1}][{j + 1}]",
                                 f"the rounding bound of {rows[i][j]!r} (half a unit of its last printed digit{by}), "
                                 f"{prec[m][i, j]:g}, is over the accepted magnitude {GAIN_MAX:g}")
        out.append(PrintedGains(values=values, precision=prec))
    return tuple(out), data


# --------------------------------------------------------------------------- case

CASE_KEYS = ("name", "system", "published", "theorem", "synthesis", "regions", "simulation", "disturbance")
SYNTHESIS_KEYS = ("gamma", "eps1", "eps2", "formulation", "Cx", "Ce", "objective", "simplified", "observer_decay",
                  "observer_weight", "rule_steps")
#: Ranges of the rule parameters of the keeps_delta_a design (pipeline.synthesis.sound): observer decay alpha
#: (1/s, 0 = none), observer weight w_L (>= 0), rule steps (a fixed count: pipeline.synthesis.ica).
RULE_RANGES = {"observer_decay": (0.0, 1e3), "observer_weight": (0.0, 1e6), "rule_steps": (0, 200)}


def _strip(path, value, fld: str) -> Strip:
    if not isinstance(value, dict):
        raise InputError(path, fld, "must be a table {a = ..., b = ...}")
    _no_unknown(path, value, ("a", "b"), fld)
    a = _in_range(path, _require(path, value, "a", fld + "."), fld + ".a", -STRIP_MAX, STRIP_MAX)
    b = _in_range(path, _require(path, value, "b", fld + "."), fld + ".b", -STRIP_MAX, STRIP_MAX)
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
    if np.abs(m).max() > MATRIX_MAX:
        raise InputError(path, fld, f"entries must satisfy |x| <= {MATRIX_MAX:g}")
    if m.shape != (n, n):
        # z_c = C_x x + C_e e has one row per state in the paper (n x n, "given constant matrices"), and
        # the separated baseline's per-area congruences assume it (pipeline.synthesis.separated)
        raise InputError(path, fld, f"must be {n}x{n} (one row and one column per state), "
                                    f"got {m.shape[0]}x{m.shape[1]}")
    return m


def load_case(path: str | Path) -> Case:
    """Read and validate a case file and the system and published-gain files it names."""
    path = Path(path)
    data = _read_toml(path)
    _no_unknown(path, data, CASE_KEYS, "")
    name = _string(path, _require(path, data, "name", ""), "name")
    if not NAME_RE.fullmatch(name):
        raise InputError(path, "name", f"{name!r} must match {NAME_RE.pattern} (it names the output folder)")
    if name in RESERVED_NAMES:
        raise InputError(path, "name", f"{name!r} is reserved (reserved: {', '.join(sorted(RESERVED_NAMES))})")
    sys_rel = _string(path, _require(path, data, "system", ""), "system")
    system, sys_data = _load_system(_inside(path, sys_rel, "system"))
    theorem = _require(path, data, "theorem", "")
    if type(theorem) is not int or theorem not in (2, 3):   # 3.0 == 3, but would print "Theorem 3.0"
        raise InputError(path, "theorem", f"must be 2 (Case 1) or 3 (Case 2), got {theorem!r}")

    syn = _require(path, data, "synthesis", "")
    if not isinstance(syn, dict):
        raise InputError(path, "synthesis", "must be a table")
    _no_unknown(path, syn, SYNTHESIS_KEYS, "synthesis")
    gamma, eps1, eps2 = (_in_range(path, _positive(path, _require(path, syn, k, "synthesis."), f"synthesis.{k}"),
                                   f"synthesis.{k}", *SYNTHESIS_RANGES[k]) for k in ("gamma", "eps1", "eps2"))
    n = 5 * system.n_areas
    synthesis = {}
    if "formulation" in syn:
        f = _string(path, syn["formulation"], "synthesis.formulation")
        if f not in FORMULATIONS:
            raise InputError(path, "synthesis.formulation", f"unknown formulation {f!r} (allowed: {', '.join(FORMULATIONS)})")
        synthesis["formulation"] = f
    if "simplified" in syn:
        f = _string(path, syn["simplified"], "synthesis.simplified")
        if f not in LMI_VARIANTS:
            raise InputError(path, "synthesis.simplified", f"unknown variant {f!r} (allowed: {', '.join(LMI_VARIANTS)})")
        synthesis["simplified"] = f
    for key, (lo, hi) in RULE_RANGES.items():
        if key in syn:
            if key == "rule_steps":
                v = syn[key]
                if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                    raise InputError(path, f"synthesis.{key}", f"must be an integer in [{lo}, {hi}], got {v!r}")
                synthesis[key] = int(v)
            else:
                synthesis[key] = _in_range(path, _number(path, syn[key], f"synthesis.{key}"), f"synthesis.{key}", lo, hi)
    if "objective" in syn:
        o = _string(path, syn["objective"], "synthesis.objective")
        if o not in OBJECTIVES:
            raise InputError(path, "synthesis.objective", f"unknown objective {o!r} (allowed: {', '.join(OBJECTIVES)})")
        synthesis["objective"] = o
    for key in ("Cx", "Ce"):
        if key in syn:
            synthesis[key] = _output_choice(path, syn[key], f"synthesis.{key}", n)
    # C_x and C_e share their row count (z_c = C_x x + C_e e): every choice, named or explicit, is n x n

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
    horizon = _in_range(path, horizon, "simulation.horizon", DT_MIN, HORIZON_MAX)
    dt = _positive(path, _require(path, sim, "dt", "simulation."), "simulation.dt")
    dt = _in_range(path, dt, "simulation.dt", DT_MIN, HORIZON_MAX)
    if dt >= horizon:
        raise InputError(path, "simulation.dt", f"must be smaller than the horizon {horizon:g} s, got {dt:g}")
    _check_work(path, work_estimate(horizon, dt, system.n_areas))
    steps = horizon / dt
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise InputError(path, "simulation.dt", f"must divide the horizon {horizon:g} s into whole steps, got {dt:g}")

    raw = _require(path, data, "disturbance", "")
    if not isinstance(raw, list) or not raw or not all(isinstance(d, dict) for d in raw):
        raise InputError(path, "disturbance", "must be a non-empty array of tables ([[disturbance]])")
    if len(raw) > MAX_LOAD_STEPS:
        raise InputError(path, "disturbance", f"{len(raw)} load steps, over the limit of {MAX_LOAD_STEPS}")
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
        if not MIN_STEP <= abs(step) <= MAX_STEP:
            raise InputError(path, where + ".step", f"|step| must lie in [{MIN_STEP:g}, {MAX_STEP:g}] pu "
                                                    f"(a zero step is no event), got {step:g}")
        dists.append(Disturbance(time=t, area=area - 1, step=step))
    times = [d.time for d in dists]
    if times != sorted(times):
        raise InputError(path, "disturbance", "events must be listed in time order")
    net: dict[tuple[float, int], float] = {}
    for d in dists:
        net[(d.time, d.area)] = net.get((d.time, d.area), 0.0) + d.step
    for (t, a), v in net.items():
        if abs(v) < MIN_STEP:
            raise InputError(path, "disturbance", f"the steps of area {a + 1} at t = {t:g} s add up to {v:g} pu: "
                                                  f"a net-zero load event is no event")
    need = MIN_WINDOW_SAMPLES * dt
    if horizon - times[-1] < need * (1 - 1e-9):
        raise InputError(path, "simulation.horizon",
                         f"{horizon:g} s leaves {horizon - times[-1]:g} s after the last load step at {times[-1]:g} s; "
                         f"its metrics need at least {MIN_WINDOW_SAMPLES} samples ({need:g} s at dt = {dt:g} s): "
                         f"horizon >= {times[-1] + need:g} s")

    files = [path, system.path]
    published = None
    fields = {k: canonical_json(data[k]) if k in data else "absent" for k in CASE_KEYS}
    fields["system"] = canonical_json({"file": sys_rel, "content": sys_data})
    if "published" in data:
        pub_rel = _string(path, data["published"], "published")
        pub_path = _inside(path, pub_rel, "published")
        published, pub_data = _load_published(pub_path, system.n_areas)
        files.append(pub_path)
        fields["published"] = canonical_json({"file": pub_rel, "content": pub_data})
    return Case(name=name, path=path, system=system, theorem=theorem, gamma=gamma, eps1=eps1, eps2=eps2,
                control_strip=control, observer_strip=observer, horizon=horizon, dt=dt,
                disturbances=tuple(dists), published=published, synthesis=synthesis,
                input_files=tuple(files), fields=fields)


def work_estimate(horizon: float, dt: float, n_areas: int) -> dict:
    """What one case's simulation and archive cost, before anything runs.

    ``samples`` per curve (horizon / dt + 1); ``sim_values`` = samples x states
    (10 per area, Eq. (14)) x designs (3); ``archive_bytes`` = samples x areas x
    designs messages at ``ARCHIVE_BYTES_PER_MESSAGE``.
    """
    samples = horizon / dt + 1.0                     # float: may be astronomically large, never overflows here
    designs = DESIGNS_PER_CASE
    return {"samples": samples, "sim_values": samples * STATES_PER_AREA * n_areas * designs,
            "archive_bytes": samples * n_areas * designs * ARCHIVE_BYTES_PER_MESSAGE}


def _check_work(path, est: dict) -> None:
    if not est["sim_values"] <= MAX_SIM_VALUES:
        raise InputError(path, "simulation", f"needs {est['sim_values']:.3g} values (samples x states x designs = "
                                             f"{est['samples']:.3g} x ...), over the limit of {MAX_SIM_VALUES:.3g}")
    if not est["archive_bytes"] <= MAX_ARCHIVE_BYTES:
        size, limit = _distinct_mb(est["archive_bytes"], MAX_ARCHIVE_BYTES)
        raise InputError(path, "simulation", f"archive estimated at {size} ({est['samples']:.6g} samples), "
                                             f"over the limit of {limit}")


def _distinct_mb(value: float, limit: float) -> tuple[str, str]:
    """``value`` and ``limit`` in MB with as many digits as it takes for them to read differently
    (an estimate 4 bytes over the limit is not "1000 MB over the limit of 1000 MB")."""
    for digits in range(4, 16):
        a, b = f"{value / 1e6:.{digits}g} MB", f"{limit / 1e6:.{digits}g} MB"
        if a != b:
            return a, b
    return f"{value:.0f} bytes", f"{limit:.0f} bytes"


def case_files(cases_dir: str | Path) -> list[Path]:
    return sorted(Path(cases_dir).glob("case*.toml"))


def load_cases(cases_dir: str | Path) -> list[Case]:
    """Every ``case*.toml`` of a folder, validated, with names unique across the folder."""
    cases, seen = [], {}
    folder = Path(cases_dir).resolve()
    for p in case_files(cases_dir):
        if p.resolve().parent != folder:
            # a case file is read with the files beside it: a link to another folder reads that one's
            raise InputError(p, "<file>", f"resolves to {p.resolve()}, outside the cases folder {folder}")
        c = load_case(p)
        if c.name in seen:
            raise InputError(p, "name", f"{c.name!r} is already the name of {seen[c.name].name}: each case needs "
                                        f"its own name (it names the output folder)")
        seen[c.name] = p
        cases.append(c)
    return cases


def _check_unique_in_folder(path: Path, name: str) -> None:
    """``check`` of one case file: no sibling case file may carry the same name."""
    for p in case_files(path.parent):
        if p.resolve() == path.resolve():
            continue
        try:
            other = _read_toml(p).get("name")
        except (InputError, OSError):
            continue                                  # a broken sibling is reported when it is checked
        if other == name:
            raise InputError(path, "name", f"{name!r} is already the name of {p.name}: each case needs its "
                                           f"own name (it names the output folder)")


def load_any(path: str | Path):
    """Validate a case, system or published-gains file, telling which it is by its keys."""
    path = Path(path)
    data = _read_toml(path)
    if "area" in data or "tie_lines" in data:       # a published-gains file has area1, area2, ... instead
        return load_system(path)
    if "theorem" in data or "simulation" in data:
        case = load_case(path)
        if path.name.startswith("case"):
            _check_unique_in_folder(path, case.name)
        return case
    if any(k.startswith("area") for k in data):
        return load_published(path, n_areas=len(data))
    raise InputError(path, "<file>", "neither a case file (theorem, simulation, ...), a system file "
                                     "(area, tie_lines) nor a published-gains file (area1, area2, ...)")
