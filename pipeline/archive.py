"""MCAP archive of the simulated responses: ``artifacts/<case>/timeseries.mcap``.

One JSON channel per design and area (``/published/area1``, ...), one message
per grid sample; log time = publish time = simulation time in ns (t = 0 at
the start of the run), and every message repeats it as ``timestamp``
{sec, nsec} so Foxglove's Plot panel can use either. Units are in the JSON
schema's property descriptions. Metadata records carry the provenance
(package versions, git commit, hashes of the case, system, published-gain and
gains files, time step); the input files themselves are attached.

Determinism: fixed writer options (zstd chunks of ``CHUNK_SIZE``, all
indexes, CRCs), messages written in time order, attachment and metadata
times 0, no wall-clock time anywhere, floats as Python's shortest
round-trip repr. Same inputs and same code -> same bytes.

Everything downstream (metrics, figures, the comparison) reads curves back
through :func:`read_topic` / :func:`read_topics`; nothing re-simulates.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from .artifacts import atomic_path, provenance, sha256
from .cases import Case
from .model import STATE_NAMES

ARCHIVE_NAME = "timeseries.mcap"
SCHEMA_NAME = "lfc.AreaSample"
PROFILE = ""  # no ROS profile: plain JSON channels
#: 1 MiB uncompressed per chunk (the library default), fixed here so reruns
#: chunk identically whatever the library's default becomes.
CHUNK_SIZE = 1024 * 1024

_STATE_UNITS = {"df": "Hz", "dPm": "pu", "dPv": "pu", "dPtie": "pu", "intACE": "pu s"}
_STATE_TEXT = {"df": "frequency deviation Delta f_i", "dPm": "mechanical power deviation Delta P_mi",
               "dPv": "valve position deviation Delta P_vi", "dPtie": "tie-line power deviation Delta P_tie,i",
               "intACE": "integral of the area control error, int ACE_i"}


def _fields() -> list[tuple[str, str, str]]:
    """(field, unit, description) of every numeric field, in message order."""
    out = [(n, _STATE_UNITS[n], f"{_STATE_TEXT[n]} (state x_i, Eq. (1))") for n in STATE_NAMES]
    out += [("ACE", "pu", "area control error ACE_i = beta_i Delta f_i + Delta P_tie,i"),
            ("u", "pu", "control input u_i = -K_i xhat_i (Eq. (10))"),
            ("d", "pu", "load deviation d_i = Delta P_Li (piecewise constant)")]
    out += [(f"{n}_hat", _STATE_UNITS[n], f"observer estimate of {_STATE_TEXT[n]} (xhat_i = z_i + H_i y_i, Eq. (3))")
            for n in STATE_NAMES]
    out += [(f"{n}_err", _STATE_UNITS[n], f"estimation error e_i = x_i - xhat_i, {n} component")
            for n in STATE_NAMES]
    return out


FIELDS = tuple(f for f, _, _ in _fields())
UNITS = {f: u for f, u, _ in _fields()}


def schema() -> dict:
    """JSON schema of one message (Foxglove reads ``description`` as help text)."""
    props = {"timestamp": {
        "type": "object", "title": "time",
        "description": "simulation time since the start of the run (s = sec + nsec 1e-9)",
        "properties": {"sec": {"type": "integer", "minimum": 0},
                       "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "required": ["sec", "nsec"]}}
    for f, unit, text in _fields():
        props[f] = {"type": "number", "description": f"{text} [{unit}]"}
    return {"title": SCHEMA_NAME, "type": "object", "properties": props,
            "required": ["timestamp", *FIELDS], "additionalProperties": False}


def topic(design: str, area: int) -> str:
    """Topic of design ``design``, zero-based area ``area`` (printed from 1 like the paper)."""
    return f"/{design}/area{area + 1}"


def time_ns(t: np.ndarray) -> np.ndarray:
    """Simulation times (s) as integer ns; exact for the 10 ms grid."""
    return np.rint(np.asarray(t) * 1e9).astype(np.int64)


def _flat(prefix: str, obj) -> dict[str, str]:
    """Nested provenance dict -> flat str -> str map (MCAP metadata is string-valued)."""
    out = {}
    if isinstance(obj, dict):
        for k in sorted(obj):
            out.update(_flat(f"{prefix}.{k}" if prefix else str(k), obj[k]))
    else:
        out[prefix] = "" if obj is None else str(obj)
    return out


def _check_finite(name: str, values: np.ndarray, ns: np.ndarray) -> None:
    """JSON has no NaN/Infinity, and a non-finite sample is a bug upstream: refuse it."""
    if not np.all(np.isfinite(values)):
        r, c = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"{name}: non-finite value {values[r, c]} in field {FIELDS[c]} at t = {ns[r] * 1e-9:g} s")


def encode(row: np.ndarray, n: int) -> bytes:
    """One message: timestamp {sec, nsec} then the fields in ``FIELDS`` order."""
    msg = {"timestamp": {"sec": n // 1_000_000_000, "nsec": n % 1_000_000_000}}
    msg.update(zip(FIELDS, row.tolist()))
    return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()


#: The same bytes as ``encode`` (json.dumps writes floats with repr and the
#: values are checked finite first), built by %-formatting: writing is
#: dominated by per-message encoding, and this is ~5x faster than json.dumps.
_TEMPLATE = ('{"timestamp":{"sec":%d,"nsec":%d},' + ",".join(f'"{f}":%r' for f in FIELDS) + "}")


def encode_fast(row: list[float], n: int) -> bytes:
    return (_TEMPLATE % (n // 1_000_000_000, n % 1_000_000_000, *row)).encode()


def write_archive(dest: str | Path, case: Case, trajectories, gains_path: str | Path | None = None,
                  prov: dict | None = None) -> Path:
    """Write every trajectory (``simulate.Trajectory``) to one MCAP file, atomically.

    The writer is finished in all cases (so the temporary file is a complete
    MCAP even when a later step fails); on any error the temporary file is
    removed and ``dest`` is left as it was.
    """
    dest = Path(dest)
    prov = provenance() if prov is None else prov
    frames = {}
    for tr in trajectories:
        for i in range(tr.n_areas):
            frames[topic(tr.design, i)] = tr.area_frame(i)
    if not frames:
        raise ValueError("no trajectories to archive")
    grids = {len(f) for f in frames.values()}
    if len(grids) != 1:
        raise ValueError(f"trajectories have different sample counts {sorted(grids)}")
    t = next(iter(frames.values()))["t"].to_numpy()
    ns = time_ns(t)

    sim_meta = {
        "case": case.name, "case_file": Path(case.path).name, "case_sha256": sha256(case.path),
        "dt_s": repr(case.dt), "horizon_s": repr(case.horizon), "n_samples": str(len(t)),
        "initial_state": "zero",
        "method": "exact: block matrix exponential per grid step, steps split at off-grid events",
        "designs": ",".join(tr.design for tr in trajectories),
        "disturbances": json.dumps([{"time_s": d.time, "area": d.area + 1, "step_pu": d.step}
                                    for d in case.disturbances]),
    }
    for p in case.input_files[1:]:
        sim_meta[f"sha256.{Path(p).name}"] = sha256(p)
    if gains_path is not None:
        sim_meta["gains_file"] = Path(gains_path).name
        sim_meta["gains_sha256"] = sha256(gains_path)

    with atomic_path(dest, suffix=".mcap") as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                        use_chunking=True, use_statistics=True, use_summary_offsets=True,
                        enable_crcs=True, enable_data_crcs=True)
        writer.start(profile=PROFILE)
        try:
            sid = writer.register_schema(SCHEMA_NAME, "jsonschema",
                                         json.dumps(schema(), sort_keys=True).encode())
            channels = []
            for tr in trajectories:
                for i in range(tr.n_areas):
                    name = topic(tr.design, i)
                    meta = {"design": tr.design, "area": str(i + 1),
                            "gains_source": (f"{Path(gains_path).name} design={tr.design}"
                                             if gains_path is not None else "in-memory design")}
                    values = frames[name][list(FIELDS)].to_numpy()
                    _check_finite(name, values, ns)
                    channels.append((writer.register_channel(name, "json", sid, meta), values.tolist()))
            # Time order across channels: a reader streaming the file sees every
            # area of every design at each instant together.
            for k, n in enumerate(ns.tolist()):
                for cid, values in channels:
                    writer.add_message(cid, log_time=n, data=encode_fast(values[k], n), publish_time=n, sequence=k)
            writer.add_metadata("provenance", _flat("", prov))
            writer.add_metadata("simulation", sim_meta)
            files = [(Path(p), "application/toml") for p in case.input_files]
            if gains_path is not None:
                files.append((Path(gains_path), "text/csv"))
            for p, media in files:
                writer.add_attachment(create_time=0, log_time=0, name=p.name, media_type=media,
                                      data=p.read_bytes())
        finally:
            writer.finish()
    return dest


# --------------------------------------------------------------------------- reading

def list_topics(path: str | Path) -> list[str]:
    """Topics in channel-id order (design order, then area)."""
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    return [c.topic for _, c in sorted(summary.channels.items())]


def _frame(rows: list[dict], times: list[int]) -> pd.DataFrame:
    df = pd.DataFrame.from_records(rows, columns=["timestamp", *FIELDS])
    ts = df.pop("timestamp")
    sec = np.array([x["sec"] for x in ts], dtype=np.int64)
    nsec = np.array([x["nsec"] for x in ts], dtype=np.int64)
    log = np.array(times, dtype=np.int64)
    if np.any(np.diff(log) < 0):
        raise ValueError("messages of a topic are not in log-time order")
    if not np.array_equal(sec * 1_000_000_000 + nsec, log):
        raise ValueError("timestamp field disagrees with the message log time")
    df.insert(0, "t", log / 1e9)
    return df


def read_topics(path: str | Path, topics: list[str] | None = None) -> dict[str, pd.DataFrame]:
    """Several topics in one pass over the file: {topic: DataFrame(t [s], fields...)}."""
    rows: dict[str, list] = {}
    times: dict[str, list] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True)
        # File order, not log_time_order=True: the writer stores messages in time
        # order already, and the reader's heap merge costs more than the decode.
        # _frame checks the order, so a file written otherwise is refused.
        for _, channel, msg in reader.iter_messages(topics=topics, log_time_order=False):
            rows.setdefault(channel.topic, []).append(msg.data)
            times.setdefault(channel.topic, []).append(msg.log_time)
    missing = [t for t in (topics or []) if t not in rows]
    if missing:
        raise KeyError(f"{path}: no messages on topic(s) {missing}")
    # One JSON parse per topic (the payloads joined into an array) instead of one per message
    return {name: _frame(json.loads(b"[" + b",".join(rows[name]) + b"]"), times[name]) for name in rows}


def read_topic(path: str | Path, topic_name: str) -> pd.DataFrame:
    """One topic as a DataFrame: column t (s) and one column per field of ``FIELDS``."""
    return read_topics(path, [topic_name])[topic_name]


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as fh:
        return {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}


def read_attachments(path: str | Path) -> dict[str, bytes]:
    with open(path, "rb") as fh:
        return {a.name: a.data for a in make_reader(fh).iter_attachments()}


def designs_in(path: str | Path) -> list[str]:
    """Design names in archive order, from the topics /<design>/area<i>."""
    return list(dict.fromkeys(t.split("/")[1] for t in list_topics(path)))
