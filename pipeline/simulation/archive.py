"""MCAP archive of the simulated responses: ``artifacts/<case>/timeseries.mcap``.

Layout: one CDR channel per design (``/published``, ``/integrated``, ...) under the ROS 2
profile, one message per grid sample holding every area: ``timestamp`` (a
``builtin_interfaces/Time``), then ``area1``, ``area2``, ... each a ``lfc_msgs/AreaSample``
of ``FIELDS`` as float64. Log time = publish time = simulation time in ns (t = 0 at the start
of the run), repeated in ``timestamp`` so Foxglove's Plot panel can use either; a curve is
the message path ``/published.area1.df`` (message fields are ``FIELDS`` in ROS 2 spelling,
:func:`wire_name`: ``dPtie`` is ``dptie``). The schema is the ``ros2msg`` text
(:func:`schema`): every field carries its meaning and unit as a comment (``# ... [Hz]``).
Metadata records carry the provenance (package versions, git commit, hashes of the case,
system, published-gain and gains files, time step); the input files themselves are attached.

The readers keep the logical topics of the first layout, ``/<design>/area<i>``
(``topic``): ``list_topics``, ``read_topics`` and ``read_topic`` return the same names and
the same frames (column t in s, then ``FIELDS``) as before, so metrics, figures and the
comparison did not change.

Why this layout and this encoding (bench/bench_archive.py prints the numbers, side by side in
one run, on the designs a reproduce archives; Case 1: 4 designs x 3 areas x 6001 samples):

* The first layout, one JSON message per design, area and sample (72,012 messages), spent its
  time per message: mcap's Python writer and reader cost ~5-10 us a message, and %-formatting
  the floats (the old ``encode_fast``: 1.3x json.dumps in issue 9, 1.5x in bench_archive, not
  the 5x its comment claimed) and json.loads the rest.
* One JSON message per design and sample (24,004 messages, msgspec in C) cut that about 3.5x,
  to 0.48-0.67 s a case for write + read back (Case 2, Case 1), most of it formatting and
  parsing decimal text, in 10.3-14.4 MB of zstd chunks.
* CDR (this layout): every message of a file has the same fixed size (4-byte encapsulation
  header, 8-byte time, 8 bytes a value, no padding: doubles land 8-aligned), so a design's
  messages are one numpy array written with ``tobytes`` and read back with one
  ``np.frombuffer`` per chunk, bit for bit, and binary doubles compress better than decimal
  text (6.5-9.5 MB). Write + read back: 0.12-0.16 s a case (decode 0.02-0.03 s), 4x the
  JSON layout in the same run. CDR with a ``ros2msg`` schema is a well-known MCAP
  encoding that Foxglove decodes and plots natively. tests/simulation/test_archive.py decodes every
  message with two third-party decoders as the cross-check of ours: mcap-ros2-support-fast
  (Python), and Foxglove's own @foxglove/rosmsg + @foxglove/rosmsg2-serialization (node,
  pinned in tests/foxglove; slow marker), which refused the first draft's field names
  (``Invalid field name: dPm``): hence :func:`wire_name`.

Determinism: fixed writer options (zstd chunks of ``CHUNK_SIZE``, all indexes, CRCs),
messages written in time order, attachment and metadata times 0, no wall-clock time
anywhere, values as IEEE doubles. Same inputs and same code -> same bytes.

Everything downstream (metrics, figures, the comparison) reads curves back through
:func:`read_topic` / :func:`read_topics`; nothing re-simulates.
"""
from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import pandas as pd
from mcap.reader import make_reader
from mcap.records import MessageIndex
from mcap.writer import CompressionType, IndexType, Writer

from ..infra.artifacts import atomic_path, sha256
from ..infra.provenance import provenance
from ..paper.cases import Case
from ..model.plant import STATE_NAMES

ARCHIVE_NAME = "timeseries.mcap"
SCHEMA_NAME = "lfc_msgs/msg/DesignSample"
AREA_TYPE = "lfc_msgs/AreaSample"
PROFILE = "ros2"  # CDR channels with ros2msg schemas: the MCAP ROS 2 profile
MESSAGE_ENCODING, SCHEMA_ENCODING = "cdr", "ros2msg"
#: 1 MiB uncompressed per chunk (the library default), fixed here so reruns
#: chunk identically whatever the library's default becomes.
CHUNK_SIZE = 1024 * 1024
#: CDR encapsulation header: representation CDR_LE (0x0001, big-endian on the wire), options 0.
CDR_LE = b"\x00\x01\x00\x00"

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


def wire_name(field: str) -> str:
    """The message field of column ``field`` (``FIELDS``): lower case with underscores
    (``dPm`` -> ``dpm``, ``intACE_hat`` -> ``int_ace_hat``), because ROS 2 field names must match
    ``[a-z](_?[a-z0-9]+)*`` (rosidl's rule, which Foxglove's ros2msg parser enforces: it
    refuses the whole schema otherwise). The readers give the frames ``FIELDS`` names."""
    return field.replace("intACE", "int_ace").replace("ACE", "ace").lower()


def area_key(area: int) -> str:
    """Message field of zero-based area ``area`` (printed from 1 like the paper)."""
    return f"area{area + 1}"


_RULE = "=" * 80


def schema(n_areas: int) -> str:
    """``ros2msg`` text of one message of an ``n_areas`` system: the message, then each type it
    uses after a ``MSG:`` separator (the concatenated form rosbag2 writes and Foxglove reads).
    Every value field's comment ends with its unit in brackets."""
    lines = [f"# {SCHEMA_NAME}: one simulation sample of every control area of one design",
             "builtin_interfaces/Time timestamp  # simulation time since the start of the run [s]"]
    lines += [f"{AREA_TYPE} {area_key(i)}  # signals of control area {i + 1}" for i in range(n_areas)]
    lines += [_RULE, f"MSG: {AREA_TYPE}"]
    lines += [f"float64 {wire_name(f)}  # {text} [{unit}]" for f, unit, text in _fields()]
    lines += [_RULE, "MSG: builtin_interfaces/Time", "int32 sec  # [s]", "uint32 nanosec  # [ns]"]
    return "\n".join(lines) + "\n"


def payload_dtype(n_areas: int) -> np.dtype:
    """numpy view of one CDR message (little-endian, no padding: after the 4-byte encapsulation
    header the body starts at offset 0, the time's two 4-byte fields fill 8 bytes and every
    float64 is then 8-aligned, as CDR requires)."""
    return np.dtype([("encapsulation", "V4"), ("sec", "<i4"), ("nanosec", "<u4"),
                     ("values", "<f8", (n_areas * len(FIELDS),))])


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
    """A non-finite sample is a bug upstream (CDR would store it, a plot would hide it):
    refuse it."""
    if not np.all(np.isfinite(values)):
        r, c = np.argwhere(~np.isfinite(values))[0]
        raise ValueError(f"{name}: non-finite value {values[r, c]} in field {FIELDS[c % len(FIELDS)]} "
                         f"at t = {ns[r] * 1e-9:g} s")


def design_values(tr) -> np.ndarray:
    """(K, N * len(FIELDS)) samples of one trajectory, area-major in ``FIELDS`` order.

    Only ``design``, ``n_areas`` and ``area_frame`` of the trajectory are used (the contract
    of the first layout's writer; tests pass stand-ins)."""
    return np.hstack([tr.area_frame(i)[list(FIELDS)].to_numpy(dtype=float) for i in range(tr.n_areas)])


def encode_all(values: np.ndarray, ns: np.ndarray, n_areas: int) -> np.ndarray:
    """Every message of one design as one array of ``payload_dtype(n_areas)`` (``values`` from
    ``design_values``, ``ns`` the log times in ns); ``out[k].tobytes()`` is message k's CDR."""
    ns = np.asarray(ns, dtype=np.int64)
    out = np.empty(len(ns), dtype=payload_dtype(n_areas))
    out["encapsulation"] = np.frombuffer(CDR_LE, dtype="V4")[0]
    out["sec"], out["nanosec"] = np.divmod(ns, 1_000_000_000)
    out["values"] = values
    return out


def encode(row: list[float], n: int, n_areas: int) -> bytes:
    """One message: timestamp then area1..areaN, each with ``FIELDS`` in order (``row``
    area-major, as from ``design_values``)."""
    return encode_all(np.asarray([row], dtype=float), [n], n_areas).tobytes()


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
    chunk boundaries and bytes (tests/simulation/test_archive.py compares the files byte for byte with the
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


def writer_options() -> dict:
    """The mcap ``Writer`` options of every archive (fixed: same inputs, same bytes): zstd chunks
    of ``CHUNK_SIZE``, every index, statistics, summary offsets and CRCs."""
    return dict(chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                repeat_channels=True, repeat_schemas=True, use_chunking=True, use_statistics=True,
                use_summary_offsets=True, enable_crcs=True, enable_data_crcs=True)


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
    values = [design_values(tr) for tr in trajectories]
    # every trajectory samples the same grid; one may end early (a diverged design, simulate.DIVERGED)
    longest = max(range(len(values)), key=lambda j: len(values[j]))
    t = trajectories[longest].area_frame(0)["t"].to_numpy()
    for tr in trajectories:
        tj = tr.area_frame(0)["t"].to_numpy()
        if len(tj) == 0 or not np.array_equal(tj, t[:len(tj)]):
            raise ValueError(f"trajectory {tr.design!r} is not sampled on the grid of the others")
    ns = time_ns(t)
    ns_list = ns.tolist()
    if ns_list and (ns_list[0] < 0 or ns_list[-1] // 1_000_000_000 > np.iinfo(np.int32).max):
        raise ValueError(f"simulation times {t[0]:g}..{t[-1]:g} s do not fit builtin_interfaces/Time")

    sim_meta = {
        "case": case.name, "case_file": Path(case.path).name, "case_sha256": sha256(case.path),
        "dt_s": repr(case.dt), "horizon_s": repr(case.horizon), "n_samples": str(len(ns)),
        "initial_state": "zero",
        "method": "exact: block matrix exponential per grid step, steps split at off-grid events",
        "designs": ",".join(tr.design for tr in trajectories),
        "n_areas": str(n_areas),
        "layout": "one channel per design, one message per sample, fields area<i>.<signal>",
        "encoding": f"{MESSAGE_ENCODING} little-endian, schema {SCHEMA_NAME} ({SCHEMA_ENCODING})",
        "disturbances": json.dumps([{"time_s": d.time, "area": d.area + 1, "step_pu": d.step}
                                    for d in case.disturbances]),
    }
    for p in case.input_files[1:]:
        sim_meta[f"sha256.{Path(p).name}"] = sha256(p)
    if gains_path is not None:
        sim_meta["gains_file"] = Path(gains_path).name
        sim_meta["gains_sha256"] = sha256(gains_path)

    with atomic_path(dest, suffix=".mcap") as tmp, open(tmp, "wb") as fh:
        writer = writer_class(fh, **writer_options())
        writer.start(profile=PROFILE)
        try:
            sid = writer.register_schema(SCHEMA_NAME, SCHEMA_ENCODING, schema(n_areas).encode())
            channels = []
            for tr, vals in zip(trajectories, values):
                name = channel_topic(tr.design)
                meta = {"design": tr.design, "n_areas": str(n_areas),
                        "gains_source": (f"{Path(gains_path).name} design={tr.design}"
                                         if gains_path is not None else "in-memory design")}
                _check_finite(name, vals, ns)
                raw, size = encode_all(vals, ns[:len(vals)], n_areas).tobytes(), payload_dtype(n_areas).itemsize
                channels.append((writer.register_channel(name, MESSAGE_ENCODING, sid, meta),
                                 [raw[i:i + size] for i in range(0, len(raw), size)]))
            # Time order across channels: a reader streaming the file sees every
            # design at each instant together.
            add = writer.add_message
            for k, n in enumerate(ns_list):
                for cid, msgs in channels:
                    if k < len(msgs):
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


#: One MCAP message record (opcode, record length, channel id, sequence, log time, publish time).
_RECORD_HEAD = [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                ("log_time", "<u8"), ("publish_time", "<u8")]


def _chunk_records(ci, data: bytes):
    """The message records of one decompressed chunk: (channel ids, log times, payloads as a
    (n, size) uint8 array, or lists of bytes when the sizes differ).

    Leading schema and channel records are walked one by one; the messages after them are
    viewed as one numpy record array when every record has the first one's size (what
    ``write_archive`` writes), and walked one by one otherwise."""
    p, end = 0, len(data)
    while p < end:
        op, length = _REC.unpack_from(data, p)
        if op == _OP_MESSAGE:
            break
        p += 9 + length
    if p > end:
        raise ValueError(f"chunk at {ci.chunk_start_offset}: records overrun the chunk (corrupt archive)")
    if p == end:
        return np.zeros(0, np.uint16), np.zeros(0, np.uint64), np.zeros((0, 0), np.uint8)
    size = 9 + length
    if (end - p) % size == 0:
        rec = np.frombuffer(data, dtype=np.dtype(_RECORD_HEAD + [("payload", "u1", (size - 31,))]), offset=p)
        if np.all(rec["op"] == _OP_MESSAGE) and np.all(rec["length"] == length):
            return rec["channel"], rec["log_time"], rec["payload"]
    cids, times, payloads = [], [], []
    while p < end:
        op, length = _REC.unpack_from(data, p)
        if op == _OP_MESSAGE:
            cid, _, log_time, _ = _MSG.unpack_from(data, p + 9)
            cids.append(cid)
            times.append(log_time)
            payloads.append(data[p + 9 + _MSG.size:p + 9 + length])
        p += 9 + length
    if p != end:
        raise ValueError(f"chunk at {ci.chunk_start_offset}: records overrun the chunk (corrupt archive)")
    return np.array(cids, np.uint16), np.array(times, np.uint64), payloads


def _iter_chunks(fh, summary):
    """Every chunk's records (``_chunk_records``), in file order.

    Reads each chunk once and checks its size and CRC (mcap's reader builds a record object
    per message: ~5x slower here). Only zstd and uncompressed ("") chunks, i.e. what
    ``write_archive`` writes, are accepted.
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
        yield _chunk_records(ci, data)


def _check_schema(path, summary, layout) -> None:
    """Every channel this reader decodes is CDR with this layout's schema, word for word (the
    payload view relies on its field order)."""
    for cid, (design, n) in layout.items():
        ch = summary.channels[cid]
        sch = summary.schemas.get(ch.schema_id)
        if (ch.message_encoding != MESSAGE_ENCODING or sch is None or sch.encoding != SCHEMA_ENCODING
                or sch.name != SCHEMA_NAME or sch.data != schema(n).encode()):
            raise ValueError(f"{path}: channel {ch.topic} is not {MESSAGE_ENCODING} with this layout's "
                             f"{SCHEMA_NAME} schema of {n} areas")


def _rows(parts: list, size: int) -> np.ndarray | None:
    """One channel's payloads, chunk by chunk (``_chunk_records``: arrays, or lists of bytes), as
    one (n, size) uint8 array; None when any message is not ``size`` bytes."""
    rows = []
    for p in parts:
        if not isinstance(p, np.ndarray):
            if any(len(x) != size for x in p):
                return None
            p = np.frombuffer(b"".join(p), np.uint8).reshape(len(p), size)
        elif p.shape[1] != size:
            return None
        rows.append(p)
    return np.concatenate(rows)


def _frames(path, design: str, n_areas: int, payloads: np.ndarray | None, times: np.ndarray,
            areas: list[int]) -> dict[str, pd.DataFrame]:
    """The frames of one channel's areas ``areas``; ``payloads`` from ``_rows`` (None: a message
    of the wrong size)."""
    log = times.astype(np.int64)
    if np.any(np.diff(log) < 0):
        raise ValueError(f"{path}: messages of {channel_topic(design)} are not in log-time order")
    dt = payload_dtype(n_areas)
    if payloads is None:
        raise ValueError(f"{path}: {channel_topic(design)}: message does not match the schema "
                         f"({dt.itemsize} bytes of CDR for {n_areas} areas)")
    msgs = np.ascontiguousarray(payloads).view(dt).reshape(-1)
    if np.any(msgs["encapsulation"] != np.frombuffer(CDR_LE, dtype="V4")[0]):
        raise ValueError(f"{path}: {channel_topic(design)}: message does not match the schema "
                         f"(encapsulation header not CDR little-endian)")
    if not np.array_equal(msgs["sec"].astype(np.int64) * 1_000_000_000 + msgs["nanosec"], log):
        raise ValueError(f"{path}: {channel_topic(design)}: timestamp field disagrees with the message log time")
    m, vals = len(FIELDS), msgs["values"]
    out = {}
    t = log / 1e9
    for i in areas:
        df = pd.DataFrame(vals[:, i * m:(i + 1) * m], columns=list(FIELDS))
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
        _check_schema(path, summary, {cid: layout[cid] for cid in want})
        parts: dict[int, list] = {cid: [] for cid in want}
        for cids, times, payloads in _iter_chunks(fh, summary):
            for cid in want:
                sel = cids == cid
                if np.any(sel):
                    parts[cid].append((times[sel], payloads[sel] if isinstance(payloads, np.ndarray)
                                       else [p for p, s in zip(payloads, sel) if s]))
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out: dict[str, pd.DataFrame] = {}
    for cid, areas in want.items():
        name = channel_topic(layout[cid][0])
        if not parts[cid]:
            raise KeyError(f"{path}: no messages on channel {name}")
        times = np.concatenate([t for t, _ in parts[cid]])
        payloads = _rows([p for _, p in parts[cid]], payload_dtype(layout[cid][1]).itemsize)
        if counts and counts.get(cid, len(times)) != len(times):
            raise ValueError(f"{path}: {name}: {len(times)} messages read, statistics say {counts[cid]}")
        out.update(_frames(path, layout[cid][0], layout[cid][1], payloads, times, areas))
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
