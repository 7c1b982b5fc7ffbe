"""The text of ``DATA.md``: every table of ``infra.schema.TABLES`` with its columns' meaning, unit and
index base (the report stage writes it beside the artifacts)."""
from __future__ import annotations

from ..infra.schema import DESIGN_NAMES, SIGNAL_UNITS, TABLES


def _cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def data_dictionary() -> str:
    """Markdown text of ``artifacts/DATA.md``: every table and column with meaning, unit and index base."""
    lines = ["# Data dictionary", "",
             "Generated from `pipeline/infra/schema.py`, the schema every CSV is validated against when it is written "
             "(`pipeline.infra.artifacts.write_csv`), so it matches the files: a table, column or metric name not "
             "listed here cannot be written.", "",
             "Conventions, the paper's: every index is **1-based** (areas, matrix rows and columns, load steps, "
             "draws, and the `{i}`, `{j}` in column names); 0 appears only where a column says what it means "
             "(`area` 0 = not per area; `row` = `col` = 0 = the whole matrix). `{design}` in a column name stands "
             "for a design name. Time in s, frequency in Hz, power in pu (system base); eigenvalues: real part "
             "in 1/s, imaginary part in rad/s; `-` = dimensionless. Equation and figure numbers are the compiled "
             "paper's (composite loop Eq. (14), Theorem 2's LMI (22), Theorem 3's (27)-(29), cond1-cond4 "
             "(6)-(9)).", "",
             "`<case>` is the case name (`case1`, `case2`). Empty cells mean 'not applicable' or 'not computed'; "
             "booleans are `True`/`False` (in `value` columns of long tables, 1/0).", "",
             "Designs (the `design` column, and `{design}` in column names):", "",
             *[f"- `{n}`: {m}" for n, m in DESIGN_NAMES], "",
             "Tables: " + ", ".join(f"[`{t.name}`](#{t.name.replace('.', '')})" for t in TABLES.values()) + ".",
             ""]
    for t in TABLES.values():
        where = f"artifacts/{t.folder}{t.name}"
        lines += [f"## `{t.name}`", "", f"{t.meaning[0].upper() + t.meaning[1:]}. File: `{where}`; written by "
                  f"`pipeline/{t.writer}.py`."
                  + (f" Key (unique per row): {', '.join(f'`{k}`' for k in t.key)}." if t.key else ""), "",
                  "| column | meaning | unit | type | index base | required |", "|---|---|---|---|---|---|"]
        for c in t.columns:
            kind = c.kind + (f" ({', '.join(f'`{v}`' for v in c.values)})" if c.values else "")
            base = ("1" + (f"; 0 = {c.zero}" if c.zero else "")) if c.index else (
                "1" if "{i}" in c.name or "{j}" in c.name else "")
            lines.append(f"| `{_cell(c.name)}` | {_cell(c.meaning)} | {_cell(c.unit)} | {_cell(kind)} | {base} | "
                         f"{'yes' if c.required else 'no'} |")
        if t.entries:
            per = any(e.per_area is not None for e in t.entries)
            lines += ["", f"Values of `{t.entry_column}`:", "",
                      f"| `{t.entry_column}` | meaning | unit |" + (" per area |" if per else ""),
                      "|---|---|---|" + ("---|" if per else "")]
            for e in t.entries:
                pa = ("" if not per else " yes |" if e.per_area else " no (area 0) |" if e.per_area is False
                      else " |")
                lines.append(f"| `{e.name}` | {_cell(e.meaning)} | {_cell(e.unit)} |{pa}")
            if any("{u}" in e.unit for e in t.entries):
                lines += ["", "{u} = the unit of the row's signal: "
                          + ", ".join(f"`{k}` {v}" for k, v in SIGNAL_UNITS.items()) + "."]
        lines.append("")
    return "\n".join(lines)
