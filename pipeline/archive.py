"""MCAP archive of the simulated responses: ``artifacts/<case>/timeseries.mcap``.

Layout: one JSON channel per design (``/published``, ``/integrated``, ...), one message per
grid sample holding every area: ``{"timestamp": {sec, nsec}, "area1": {df, dPm, ...},
"area2": {...}, ...}``. Log time = publish time = simulation time in ns (t = 0 at the start
of the run), repeated in ``timestamp`` so Foxglove's Plot panel can use either; a curve is
the message path ``/published.area1.df``. Units are in the JSON schema's property
descriptions. Metadata records carry the provenance (package versions, git commit, hashes of
the case, system, published-gain and gains files, time step); the input files themselves are
attached.

The readers keep the logical topics of the first layout, ``/<design>/area<i>``
(``topic``): ``list_topics``, ``read_topics`` and ``read_topic`` return the same names and
the same frames (column t in s, then ``FIELDS``) as before, so metrics, figures and the
comparison did not change.

Why this layout and these codecs (bench/bench_archive.py, Case 1: 3 designs x 3 areas x 6001
samples, side by side in one run, prints the numbers): the first layout, one message
per design, area and sample (54,009 messages), spent its time per message, not per byte:
mcap's Python writer and reader cost ~5-10 us a message, and %-formatting the floats (the old
``encode_fast``: 1.3x json.dumps in issue 9, 1.5x in bench_archive, not the 5x its comment
claimed) and json.loads per topic the rest. Wider messages (one per design and sample: 18,003) cut the per-message
cost threefold; msgspec encodes and decodes the floats in C; the reader
(``_iter_chunk_messages``) decompresses each chunk and walks its records with
``struct.unpack_from`` instead of mcap's record objects (mcap's reader is the cross-check in
tests/test_archive.py).

Determinism: fixed writer options (zstd chunks of ``CHUNK_SIZE``, all indexes, CRCs),
messages written in time order, attachment and metadata times 0, no wall-clock time
anywhere, floats as shortest round-trip decimal (msgspec), so they read back bit for bit.
Same inputs and same code -> same bytes.

Everything downstream (metrics, figures, the comparison) reads curves back through
:func:`read_topic` / :func:`read_topics`; nothing re-simulates.
"""
from __future__ import annotations

import json
import struct
from itertools import chain
from operator import attrgetter
import zlib
from pathlib import Path

import msgspec
import numpy as np
import pandas as pd
from mcap.reader import make_reader
from mcap.records import MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from .artifacts import atomic_path, provenance, sha256
from .cases import Case
from .model import STATE_NAMES

ARCHIVE_NAME = "timeseries.mcap"
SCHEMA_NAME = "lfc.DesignSample"
PROFILE = ""  # no ROS profile: plain JSON channels
#: 1 MiB uncompressed per chunk (the library default), fixed here so reruns
#: chunk identically whatever the library's default becomes.
CHUNK_SIZE = 1024 * 1024

_STATE_UNITS = {"df": "Hz", "dPm": "pu", "dPv": "pu", "dPtie": "pu", "intACE": "pu s"}
_STATE_TEXT = {"df": "frequency deviation Delta f_i", "dPm": "mechanical power deviation Delta P_mi",
               "dPv": "valve position deviation Delta P_vi", "dPtie": "tie-line power deviation Delta P_tie,i",
               "intACE": "integral of the area control error, int ACE_i"}


def _fields() -> list[tuple[str, str, str]]:
    """(field, unit, description) of every numeric field of one area, in message order."""
    out = [(n, _STATE_UNITS[n], f"{_STATE_TEXT[n]} (state x_i, Eq. (1))") for n in STATE_NAMES]
    out += [("ACE", "pu", "area control error ACE_i = beta_i Delta f_i + Delta P_tie,i"),
            ("u", "pu", "control input u_i = -K_i xhat_i (Eq. (11))"),
            ("d", "pu", "load deviation d_i = Delta P_Li (piecewise constant)")]
    out += [(f"{n}_hat", _STATE_UNITS[n], f"observer estimate of {_STATE_TEXT[n]} (xhat_i = z_i + H_i y_i, Eq. (3))")
            for n in STATE_NAMES]
    out += [(f"{n}_err", _STATE_UNITS[n], f"estimation error e_i = x_i - xhat_i, {n} component (dynamics: Eq. (10))")
            for n in STATE_NAMES]
    return out


FIELDS = tuple(f for f, _, _ in _fields())
UNITS = {f: u for f, u, _ in _fields()}


def area_key(area: int) -> str:
    """Message field of zero-based area ``area`` (printed from 1 like the paper)."""
    return f"area{area + 1}"


def schema(n_areas: int) -> dict:
    """JSON schema of one message of an ``n_areas`` system (Foxglove reads ``description`` as
    help text). The area object is written out for every area: no ``$ref`` for a viewer to resolve."""
    area_props = {f: {"type": "number", "description": f"{text} [{unit}]"} for f, unit, text in _fields()}
    props = {"timestamp": {
        "type": "object", "title": "time",
        "description": "simulation time since the start of the run (s = sec + nsec 1e-9)",
        "properties": {"sec": {"type": "integer", "minimum": 0},
                       "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "required": ["sec", "nsec"], "additionalProperties": False}}
    for i in range(n_areas):
        props[area_key(i)] = {"type": "object", "title": f"area {i + 1}",
                              "description": f"signals of control area {i + 1}",
                              "properties": area_props, "required": list(FIELDS), "additionalProperties": False}
    return {"title": SCHEMA_NAME, "type": "object", "properties": props,
            "required": ["timestamp", *(area_key(i) for i in range(n_areas))], "additionalProperties": False}


def channel_topic(design: str) -> str:
    """MCAP channel of design ``design``."""
    return f"/{design}"


def topic(design: str, area: int) -> str:
    """Logical topic (reader's key) of design ``design``, zero-based area ``area``."""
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
    """JSON has no NaN/Infinity (msgspec would write null), and a non-finite sample is a bug
    upstream: refuse it."""
    if not np.all(np.isfinite(values)):
        r, c = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"{name}: non-finite value {values[r, c]} in field {FIELDS[c % len(FIELDS)]} "
                         f"at t = {ns[r] * 1e-9:g} s")


def design_values(tr) -> np.ndarray:
    """(K, N * len(FIELDS)) samples of one trajectory, area-major in ``FIELDS`` order.

    Only ``design``, ``n_areas`` and ``area_frame`` of the trajectory are used (the contract
    of the first layout's writer; tests pass stand-ins)."""
    return np.hstack([tr.area_frame(i)[list(FIELDS)].to_numpy(dtype=float) for i in range(tr.n_areas)])


_ENCODER = msgspec.json.Encoder()
# gc=False: numbers only, no reference cycles possible, so the collector need not track the
# ~70,000 instances a case's decode makes.
_AREA = msgspec.defstruct("AreaSample", [(f, float) for f in FIELDS], forbid_unknown_fields=True, gc=False)
_STAMP = msgspec.defstruct("Time", [("sec", int), ("nsec", int)], forbid_unknown_fields=True, gc=False)
_MESSAGES: dict[int, type] = {}


def message_type(n_areas: int) -> type:
    """msgspec Struct of one message of an ``n_areas`` system (encodes fields in declaration
    order; decodes strictly: every field, nothing else, numbers only)."""
    if n_areas not in _MESSAGES:
        _MESSAGES[n_areas] = msgspec.defstruct(
            f"DesignSample{n_areas}", [("timestamp", _STAMP)] + [(area_key(i), _AREA) for i in range(n_areas)],
            forbid_unknown_fields=True, gc=False)
    return _MESSAGES[n_areas]


def encode(row: list[float], n: int, n_areas: int) -> bytes:
    """One message: timestamp {sec, nsec} then area1..areaN, each with ``FIELDS`` in order
    (``row`` area-major, as from ``design_values``)."""
    return encode_all(np.asarray([row], dtype=float), [n], n_areas)[0]


def encode_all(values: np.ndarray, ns: list[int], n_areas: int) -> list[bytes]:
    """Every message of one design (``values`` from ``design_values``, ``ns`` the log times).

    Structs, not dicts: 0.045 s against 0.065 s for 6001 three-area messages (micro-benchmark at
    the commit that chose them).
    """
    m, msg, area, stamp, enc = len(FIELDS), message_type(n_areas), _AREA, _STAMP, _ENCODER.encode
    cuts = [(i * m, (i + 1) * m) for i in range(n_areas)]
    return [enc(msg(stamp(n // 1_000_000_000, n % 1_000_000_000), *[area(*r[a:b]) for a, b in cuts]))
            for r, n in zip(values.tolist(), ns)]


_MSG_RECORD = struct.Struct("<BQHIQQ")  # opcode, length, channel id, sequence, log time, publish time


class _MessageIndex(MessageIndex):
    """mcap's MessageIndex record, its (log time, offset) pairs packed by numpy in one call
    (the base writes two 8-byte fields per message: 36,000 calls a case)."""

    def write(self, stream) -> None:
        stream.start_record(0x07)  # MESSAGE_INDEX
        stream.write(struct.pack("<HI", self.channel_id, len(self.records) * 16))
        stream.write(np.asarray(self.records, dtype="<u8").tobytes())
        stream.finish_record()


class FastWriter(Writer):
    """mcap's ``Writer`` with a cheaper ``add_message``: the same statistics, message index,
    chunk boundaries and bytes (tests/test_archive.py compares the files byte for byte with the
    base class), one ``struct.pack`` and one buffer write per message instead of a ``Message``
    object and seven writes. Measured (18,003 messages of 1.7 kB, add + finish, no compression,
    best of 3 CPU time, loaded machine): 6.4 us -> 4.1 us a message; the rest is chunk building.
    It reaches into the base class's private state, so it falls back to the base method unless
    that state is there (mcap is pinned in requirements.lock; the byte test catches a change)."""

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0):
        cb = getattr(self, "_Writer__chunk_builder", None)
        st = getattr(self, "_Writer__statistics", None)
        if cb is None or st is None:
            return super().add_message(channel_id, log_time, data, publish_time, sequence)
        if st.message_count == 0:
            st.message_start_time = log_time
        else:
            st.message_start_time = min(log_time, st.message_start_time)
        st.message_end_time = max(log_time, st.message_end_time)
        st.channel_message_counts[channel_id] += 1
        st.message_count += 1
        if cb.num_messages == 0:
            cb.message_start_time = log_time
        else:
            cb.message_start_time = min(cb.message_start_time, log_time)
        cb.message_end_time = max(cb.message_end_time, log_time)
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = _MessageIndex(channel_id=channel_id, records=[])
        buf = cb.record_writer._buffer
        index.records.append((log_time, buf.tell()))
        cb.num_messages += 1
        buf.write(_MSG_RECORD.pack(0x05, 22 + len(data), channel_id, sequence, log_time, publish_time))
        buf.write(data)
        if buf.tell() > self._Writer__chunk_size:
            self._Writer__finalize_chunk()


def write_archive(dest: str | Path, case: Case, trajectories, gains_path: str | Path | None = None,
                  prov: dict | None = None, writer_class: type = FastWriter) -> Path:
    """Write every trajectory (``simulate.Trajectory``) to one MCAP file, atomically.

    The writer is finished in all cases (so the temporary file is a complete
    MCAP even when a later step fails); on any error the temporary file is
    removed and ``dest`` is left as it was. ``writer_class``: ``FastWriter`` or mcap's
    ``Writer`` (the same bytes; the tests and the benchmark compare them).
    """
    dest = Path(dest)
    prov = provenance() if prov is None else prov
    trajectories = list(trajectories)
    if not trajectories:
        raise ValueError("no trajectories to archive")
    areas = {tr.n_areas for tr in trajectories}
    if len(areas) != 1:
        raise ValueError(f"trajectories have different area counts {sorted(areas)}")
    n_areas = areas.pop()
    t = trajectories[0].area_frame(0)["t"].to_numpy()
    values = [design_values(tr) for tr in trajectories]
    grids = {len(v) for v in values}
    if len(grids) != 1:
        raise ValueError(f"trajectories have different sample counts {sorted(grids)}")
    ns = time_ns(t)
    ns_list = ns.tolist()

    sim_meta = {
        "case": case.name, "case_file": Path(case.path).name, "case_sha256": sha256(case.path),
        "dt_s": repr(case.dt), "horizon_s": repr(case.horizon), "n_samples": str(len(ns)),
        "initial_state": "zero",
        "method": "exact: block matrix exponential per grid step, steps split at off-grid events",
        "designs": ",".join(tr.design for tr in trajectories),
        "n_areas": str(n_areas),
        "layout": "one channel per design, one message per sample, fields area<i>.<signal>",
        "disturbances": json.dumps([{"time_s": d.time, "area": d.area + 1, "step_pu": d.step}
                                    for d in case.disturbances]),
    }
    for p in case.input_files[1:]:
        sim_meta[f"sha256.{Path(p).name}"] = sha256(p)
    if gains_path is not None:
        sim_meta["gains_file"] = Path(gains_path).name
        sim_meta["gains_sha256"] = sha256(gains_path)

    with atomic_path(dest, suffix=".mcap") as tmp, open(tmp, "wb") as fh:
        writer = writer_class(fh, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                        use_chunking=True, use_statistics=True, use_summary_offsets=True,
                        enable_crcs=True, enable_data_crcs=True)
        writer.start(profile=PROFILE)
        try:
            sid = writer.register_schema(SCHEMA_NAME, "jsonschema",
                                         json.dumps(schema(n_areas), sort_keys=True).encode())
            channels = []
            for tr, vals in zip(trajectories, values):
                name = channel_topic(tr.design)
                meta = {"design": tr.design, "n_areas": str(n_areas),
                        "gains_source": (f"{Path(gains_path).name} design={tr.design}"
                                         if gains_path is not None else "in-memory design")}
                _check_finite(name, vals, ns)
                channels.append((writer.register_channel(name, "json", sid, meta),
                                 encode_all(vals, ns_list, n_areas)))
            # Time order across channels: a reader streaming the file sees every
            # design at each instant together.
            add = writer.add_message
            for k, n in enumerate(ns_list):
                for cid, msgs in channels:
                    add(cid, log_time=n, data=msgs[k], publish_time=n, sequence=k)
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

_OP_MESSAGE, _OP_CHUNK = 0x05, 0x06
_REC = struct.Struct("<BQ")            # opcode, record length
_MSG = struct.Struct("<HIQQ")          # channel id, sequence, log time, publish time
_CHUNK = struct.Struct("<QQQI")        # start, end, uncompressed size, uncompressed crc


def _summary(fh, path):
    summary = make_reader(fh).get_summary()
    if summary is None:
        raise ValueError(f"{path}: no summary section (truncated or not written by this package)")
    return summary


def _channel_areas(path, channels) -> dict[int, tuple[str, int]]:
    """{channel id: (design, n_areas)} from the channels' metadata."""
    out = {}
    for cid, ch in sorted(channels.items()):
        try:
            out[cid] = (ch.metadata["design"], int(ch.metadata["n_areas"]))
        except (KeyError, ValueError):
            raise ValueError(f"{path}: channel {ch.topic} lacks the design / n_areas metadata of this layout")
    return out


def list_topics(path: str | Path) -> list[str]:
    """Logical topics /<design>/area<i>, in channel-id order (design order), then area."""
    with open(path, "rb") as fh:
        summary = _summary(fh, path)
    return [topic(d, i) for d, n in _channel_areas(path, summary.channels).values() for i in range(n)]


def _iter_chunk_messages(fh, summary, wanted: set[int]):
    """(channel id, log time, data) of the messages of channels ``wanted``, in file order.

    Reads each chunk once, checks its CRC, and walks the records with ``struct.unpack_from``
    (mcap's reader builds a record object per message: ~5x slower here). Only zstd, lz4-free
    uncompressed ("") chunks, i.e. what ``write_archive`` writes, are accepted.
    """
    import zstandard

    dctx = zstandard.ZstdDecompressor()
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        fh.seek(ci.chunk_start_offset)
        raw = fh.read(ci.chunk_length)
        if len(raw) != ci.chunk_length:
            raise ValueError(f"chunk at {ci.chunk_start_offset}: truncated")
        op, _ = _REC.unpack_from(raw, 0)
        if op != _OP_CHUNK:
            raise ValueError(f"chunk at {ci.chunk_start_offset}: opcode {op:#x}, expected a chunk")
        _, _, size, crc = _CHUNK.unpack_from(raw, 9)
        pos = 9 + _CHUNK.size
        (clen,) = struct.unpack_from("<I", raw, pos)
        compression = raw[pos + 4:pos + 4 + clen].decode()
        pos += 4 + clen
        (rlen,) = struct.unpack_from("<Q", raw, pos)
        body = raw[pos + 8:pos + 8 + rlen]
        if compression == "zstd":
            data = dctx.decompress(body, max_output_size=size)
        elif compression == "":
            data = body
        else:
            raise ValueError(f"chunk at {ci.chunk_start_offset}: compression {compression!r} not supported")
        if len(data) != size or (crc != 0 and zlib.crc32(data) != crc):
            raise ValueError(f"chunk at {ci.chunk_start_offset}: CRC or size mismatch (corrupt archive)")
        p, end = 0, len(data)
        unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
        while p < end:
            op, length = unpack_rec(data, p)
            if op == _OP_MESSAGE:
                cid, _, log_time, _ = unpack_msg(data, p + 9)
                if cid in wanted:
                    yield cid, log_time, data[p + 9 + _MSG.size:p + 9 + length]
            p += 9 + length
        if p != end:
            raise ValueError(f"chunk at {ci.chunk_start_offset}: records overrun the chunk (corrupt archive)")


_DECODERS: dict[int, msgspec.json.Decoder] = {}


def _decoder(n_areas: int) -> msgspec.json.Decoder:
    if n_areas not in _DECODERS:
        _DECODERS[n_areas] = msgspec.json.Decoder(list[message_type(n_areas)])
    return _DECODERS[n_areas]


def _frames(path, design: str, n_areas: int, payloads: list[bytes], times: list[int],
            areas: list[int]) -> dict[str, pd.DataFrame]:
    log = np.array(times, dtype=np.int64)
    if np.any(np.diff(log) < 0):
        raise ValueError(f"{path}: messages of {channel_topic(design)} are not in log-time order")
    try:
        msgs = _decoder(n_areas).decode(b"[" + b",".join(payloads) + b"]")
    except msgspec.ValidationError as err:
        raise ValueError(f"{path}: {channel_topic(design)}: message does not match the schema: {err}") from None
    stamp = np.array([(m.timestamp.sec, m.timestamp.nsec) for m in msgs], dtype=np.int64).reshape(-1, 2)
    if not np.array_equal(stamp[:, 0] * 1_000_000_000 + stamp[:, 1], log):
        raise ValueError(f"{path}: {channel_topic(design)}: timestamp field disagrees with the message log time")
    astuple, m = msgspec.structs.astuple, len(FIELDS)
    pick = attrgetter(*(area_key(i) for i in areas))
    rows = (pick(msg) for msg in msgs) if len(areas) > 1 else ((pick(msg),) for msg in msgs)
    vals = np.fromiter(chain.from_iterable(astuple(a) for r in rows for a in r), dtype=float,
                       count=len(msgs) * len(areas) * m).reshape(len(msgs), len(areas) * m)
    out = {}
    t = log / 1e9
    for k, i in enumerate(areas):
        df = pd.DataFrame(vals[:, k * m:(k + 1) * m], columns=list(FIELDS))
        df.insert(0, "t", t)
        out[topic(design, i)] = df
    return out


def read_topics(path: str | Path, topics: list[str] | None = None) -> dict[str, pd.DataFrame]:
    """Several logical topics in one pass over the file: {topic: DataFrame(t [s], fields...)},
    in ``list_topics`` order (all of them when ``topics`` is None)."""
    with open(path, "rb") as fh:
        summary = _summary(fh, path)
        layout = _channel_areas(path, summary.channels)
        available = {topic(d, i): (cid, i) for cid, (d, n) in layout.items() for i in range(n)}
        names = list(available) if topics is None else list(topics)
        missing = [t for t in names if t not in available]
        if missing:
            raise KeyError(f"{path}: no messages on topic(s) {missing}")
        want: dict[int, list[int]] = {}
        for name in names:
            cid, i = available[name]
            want.setdefault(cid, []).append(i)
        payloads: dict[int, list[bytes]] = {cid: [] for cid in want}
        times: dict[int, list[int]] = {cid: [] for cid in want}
        for cid, log_time, data in _iter_chunk_messages(fh, summary, set(want)):
            payloads[cid].append(data)
            times[cid].append(log_time)
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out: dict[str, pd.DataFrame] = {}
    for cid, areas in want.items():
        if not payloads[cid]:
            raise KeyError(f"{path}: no messages on channel {channel_topic(layout[cid][0])}")
        if counts and counts.get(cid, len(payloads[cid])) != len(payloads[cid]):
            raise ValueError(f"{path}: {channel_topic(layout[cid][0])}: {len(payloads[cid])} messages read, "
                             f"statistics say {counts[cid]}")
        out.update(_frames(path, layout[cid][0], layout[cid][1], payloads[cid], times[cid], areas))
    return {name: out[name] for name in available if name in out}


def read_topic(path: str | Path, topic_name: str) -> pd.DataFrame:
    """One logical topic as a DataFrame: column t (s) and one column per field of ``FIELDS``."""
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
