"""MCAP archive: read-back, schema, provenance, structure, failure safety, the fast writer
and reader against mcap's own."""
from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import Writer
from mcap_ros2_support_fast.decoder import DecoderFactory

from pipeline.simulation import archive
from pipeline.simulation import simulate
from pipeline.paper.cases import load_case
from pipeline.model.design import Design, from_published
from pipeline.model.plant import STATE_NAMES, build_plant

from simcase import write_short_case

FIXED_PROV = {"python": "3", "packages": {"mcap": "1"}, "git_commit": "abc", "git_dirty": False}


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("arch")
    case = load_case(write_short_case(tmp, "case2"))
    plant = build_plant(case.system)
    pub = from_published(case.published, plant)
    other = Design("integrated", pub.areas)
    trs = [simulate.simulate(plant, d, case) for d in (pub, other)]
    gains = tmp / "gains.csv"
    gains.write_text("design,area,matrix,row,col,value\n")
    path = archive.write_archive(tmp / "timeseries.mcap", case, trs, gains)
    return case, trs, path, gains


def test_every_topic_reads_back_exactly(written):
    case, trs, path, _ = written
    expected = [f"/{d}/area{i}" for d in ("published", "integrated") for i in (1, 2, 3)]
    assert archive.list_topics(path) == expected
    frames = archive.read_topics(path)
    assert list(frames) == expected
    n = int(round(case.horizon / case.dt)) + 1
    for tr in trs:
        for i in range(3):
            f = frames[archive.topic(tr.design, i)]
            assert len(f) == n
            want = tr.area_frame(i)
            assert list(f.columns) == ["t", *archive.FIELDS]
            # IEEE doubles in CDR: exact read-back.
            np.testing.assert_array_equal(f[list(archive.FIELDS)].to_numpy(), want[list(archive.FIELDS)].to_numpy())
            np.testing.assert_allclose(f["t"].to_numpy(), want["t"].to_numpy(), rtol=0, atol=1e-12)
    one = archive.read_topic(path, "/integrated/area2")
    np.testing.assert_array_equal(one.to_numpy(), frames["/integrated/area2"].to_numpy())
    with pytest.raises(KeyError):
        archive.read_topic(path, "/nope/area1")


def test_schema_and_messages(written):
    _, trs, path, _ = written
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
    assert len(summary.schemas) == 1
    sch = next(iter(summary.schemas.values()))
    assert (sch.encoding, sch.name) == ("ros2msg", "lfc_msgs/msg/DesignSample")
    text = sch.data.decode()
    fields = ["df", "dPm", "dPv", "dPtie", "intACE", "ACE", "u", "d"] + \
        [f"{n}_hat" for n in STATE_NAMES] + [f"{n}_err" for n in STATE_NAMES]
    areas = ["area1", "area2", "area3"]
    main, area_def, time_def = text.split("=" * 80 + "\n")
    assert [ln.split()[:2] for ln in main.splitlines() if not ln.startswith("#")] == \
        [["builtin_interfaces/Time", "timestamp"]] + [["lfc_msgs/AreaSample", a] for a in areas]
    lines = area_def.splitlines()
    assert lines[0] == "MSG: lfc_msgs/AreaSample"
    wire = [archive.wire_name(f) for f in fields]
    assert [ln.split()[:2] for ln in lines[1:]] == [["float64", f] for f in wire]
    # ROS 2 field names (rosidl; Foxglove's ros2msg parser refuses any other): lower case.
    assert all(re.fullmatch(r"[a-z](?:_?[a-z0-9]+)*", f) for f in wire) and len(set(wire)) == len(wire)
    assert wire[:8] == ["df", "dpm", "dpv", "dptie", "int_ace", "ace", "u", "d"]
    for ln in lines[1:]:  # units in every field's comment
        assert " # " in ln and ln.endswith(("[Hz]", "[pu]", "[pu s]")), ln
    assert lines[1].endswith("[Hz]")
    assert time_def.splitlines()[0] == "MSG: builtin_interfaces/Time"
    # Foxglove's ros2msg line rule (@foxglove/rosmsg buildRos2Type, for lines without arrays,
    # defaults or constants): every line is a comment, a MSG: separator or "type name # ...".
    for ln in text.splitlines():
        assert (ln.startswith("#") or ln == "=" * 80 or re.fullmatch(r"MSG: [^ ]+", ln)
                or re.fullmatch(r"[a-zA-Z0-9_/]+\s+[a-z](?:_?[a-z0-9]+)*\s*(?:#.*)?", ln)), ln
    assert [c.topic for _, c in sorted(summary.channels.items())] == ["/published", "/integrated"]
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr" and ch.metadata["n_areas"] == "3"

    # Every message decoded by a third-party CDR decoder (mcap-ros2-support-fast, driven by the
    # schema text): the schema's shape, log time = publish time = timestamp, and values equal
    # to the trajectory's, bit for bit.
    by_design = {tr.design: archive.design_values(tr) for tr in trs}
    seen = 0
    with open(path, "rb") as fh:
        for _, ch, msg, obj in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            stamp = obj.timestamp
            assert stamp.sec * 10**9 + stamp.nanosec == msg.log_time == msg.publish_time
            row = [getattr(getattr(obj, a), f) for a in areas for f in wire]
            np.testing.assert_array_equal(row, by_design[ch.metadata["design"]][msg.sequence])
            seen += 1
    assert seen == sum(len(v) for v in by_design.values())


def test_structure_indexes_and_crcs(written):
    case, trs, path, _ = written
    n = len(trs[0].t)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    st = summary.statistics
    assert st.message_count == 2 * n and st.channel_count == 2 and st.schema_count == 1
    assert all(c == n for c in st.channel_message_counts.values())
    assert st.message_start_time == 0 and st.message_end_time == int(round(case.horizon * 1e9))
    assert summary.chunk_indexes and all(ci.message_index_offsets for ci in summary.chunk_indexes)
    assert st.attachment_count == len(summary.attachment_indexes) == 4
    assert st.metadata_count == len(summary.metadata_indexes) == 2
    # A linear read validating every chunk CRC and the data-section CRC.
    with open(path, "rb") as fh:
        count = sum(1 for _ in NonSeekingReader(fh, validate_crcs=True).iter_messages())
    assert count == 2 * n
    # Time-ordered file: log times never decrease.
    with open(path, "rb") as fh:
        times = [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]
    assert times == sorted(times)


def test_pymcap_cli_doctor(written):
    """Third-party structural check; pymcap-cli is pinned in requirements.lock (test extra)."""
    _, _, path, _ = written
    exe = Path(sys.executable).with_name("pymcap-cli")
    exe = str(exe) if exe.exists() else shutil.which("pymcap-cli")
    assert exe, "pymcap-cli missing: install the project with `make venv` (it is in requirements.lock)"
    out = subprocess.run([exe, "doctor", "--strict-message-order", str(path)], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def test_provenance_and_attachments(written):
    case, _, path, gains = written
    meta = archive.read_metadata(path)
    assert set(meta) == {"provenance", "simulation"}
    sim = meta["simulation"]
    assert sim["case_sha256"] == archive.sha256(case.path)
    assert sim["gains_sha256"] == archive.sha256(gains)
    assert float(sim["dt_s"]) == case.dt and int(sim["n_samples"]) == 401
    assert sim["designs"] == "published,integrated"
    assert [d["time_s"] for d in json.loads(sim["disturbances"])] == [0.5, 1.005, 2.0, 2.0]
    prov = meta["provenance"]
    assert "packages.mcap" in prov and "git_commit" in prov and "packages.numpy" in prov
    att = archive.read_attachments(path)
    assert att[case.path.name] == case.path.read_bytes()
    assert att["gains.csv"] == gains.read_bytes()
    assert set(att) == {p.name for p in case.input_files} | {"gains.csv"}


def test_deterministic_bytes(written, tmp_path):
    case, trs, _, gains = written
    a = archive.write_archive(tmp_path / "a.mcap", case, trs, gains, prov=FIXED_PROV)
    b = archive.write_archive(tmp_path / "b.mcap", case, trs, gains, prov=FIXED_PROV)
    assert a.read_bytes() == b.read_bytes()


def test_failure_leaves_no_half_written_file(written, tmp_path, monkeypatch):
    """NaN in the last sample of the last channel: raised while writing, after
    the writer started; finish() still runs, dest keeps its old content, and
    no temporary file is left behind."""
    case, trs, _, gains = written
    bad_x = trs[1].x.copy()
    bad_x[-1, -1] = np.nan
    bad = dataclasses.replace(trs[1], x=bad_x)
    dest = tmp_path / "timeseries.mcap"
    dest.write_bytes(b"previous archive")
    finished = []
    real_finish = archive.Writer.finish
    monkeypatch.setattr(archive.Writer, "finish", lambda self: (finished.append(1), real_finish(self))[1])
    with pytest.raises(ValueError, match="non-finite"):
        archive.write_archive(dest, case, [trs[0], bad], gains, prov=FIXED_PROV)
    assert finished == [1]
    assert dest.read_bytes() == b"previous archive"
    assert os.listdir(tmp_path) == ["timeseries.mcap"]


def test_failure_mid_stream_also_safe(written, tmp_path, monkeypatch):
    """An error from the writer itself halfway through the messages."""
    case, trs, _, gains = written
    real_add = archive.FastWriter.add_message
    calls = []

    def flaky(self, *a, **k):
        calls.append(1)
        if len(calls) == 300:
            raise OSError("disk full (simulated)")
        return real_add(self, *a, **k)

    monkeypatch.setattr(archive.FastWriter, "add_message", flaky)
    with pytest.raises(OSError):
        archive.write_archive(tmp_path / "x.mcap", case, trs, gains, prov=FIXED_PROV)
    assert os.listdir(tmp_path) == []


def test_encoder_round_trips_every_float_exactly():
    """CDR stores IEEE doubles: the message's bytes are the header, the time and the values
    themselves, across magnitudes, signed zeros and subnormals."""
    rng = np.random.default_rng(0)
    m = len(archive.FIELDS)
    for _ in range(300):
        row = rng.normal(size=2 * m) * 10.0 ** rng.integers(-310, 300, size=2 * m)
        row[:3] = 0.0, -0.0, 5e-324
        n = int(rng.integers(0, 10 ** 12))
        data = archive.encode(row.tolist(), n, 2)
        assert data[:4] == b"\x00\x01\x00\x00" and len(data) == 12 + 8 * 2 * m
        assert struct.unpack_from("<iI", data, 4) == (n // 10 ** 9, n % 10 ** 9)
        back = np.frombuffer(data, "<f8", offset=12)
        assert np.array_equal(back, row) and np.signbit(back[1])


def test_fast_writer_writes_the_bytes_mcap_writer_would(written, tmp_path):
    """FastWriter reaches into mcap's Writer for speed: it must change nothing in the file."""
    case, trs, _, gains = written
    a = archive.write_archive(tmp_path / "fast.mcap", case, trs, gains, prov=FIXED_PROV)
    b = archive.write_archive(tmp_path / "lib.mcap", case, trs, gains, prov=FIXED_PROV, writer_class=Writer)
    assert a.read_bytes() == b.read_bytes()


@pytest.mark.parametrize("chunk_size", [1, 2000, 8192, 65536])
def test_fast_writer_bytes_across_chunk_boundaries(written, tmp_path, monkeypatch, chunk_size):
    """FastWriter.add_message closes chunks where mcap's Writer does: identical bytes with chunks
    of one message, of a few, and of many (the short case fits in one 1 MiB chunk, so the test
    above never crosses a chunk boundary)."""
    case, trs, _, gains = written
    monkeypatch.setattr(archive, "CHUNK_SIZE", chunk_size)
    a = archive.write_archive(tmp_path / "fast.mcap", case, trs, gains, prov=FIXED_PROV)
    b = archive.write_archive(tmp_path / "lib.mcap", case, trs, gains, prov=FIXED_PROV, writer_class=Writer)
    assert a.read_bytes() == b.read_bytes()
    with open(a, "rb") as fh:
        assert make_reader(fh).get_summary().statistics.chunk_count > (1 if chunk_size < 65536 else 0)


def test_chunk_reader_agrees_with_mcap_reader(written, tmp_path):
    """Our chunk walker yields exactly mcap's messages (channel, log time, bytes), in file order:
    through the one-array view (equal-size records) and through the record-by-record walk
    (a file whose messages differ in size)."""
    _, _, path, _ = written

    def ours(p):
        with open(p, "rb") as fh:
            summary = make_reader(fh).get_summary()
            return [(int(c), int(t), bytes(d)) for cids, ts, ps in archive._iter_chunks(fh, summary)
                    for c, t, d in zip(cids, ts, ps)]

    def theirs(p):
        with open(p, "rb") as fh:
            return [(ch.id, m.log_time, m.data) for _, ch, m in
                    make_reader(fh, validate_crcs=True).iter_messages(log_time_order=False)]

    assert ours(path) == theirs(path)
    mixed = tmp_path / "mixed.mcap"
    with open(mixed, "wb") as fh:
        w = Writer(fh)
        w.start()
        cid = w.register_channel("/x", "raw", 0)
        for k in range(50):
            w.add_message(cid, log_time=k, data=bytes(range(k % 7)), publish_time=k)
        w.finish()
    assert ours(mixed) == theirs(mixed) and len(ours(mixed)) == 50


def test_corrupt_chunk_is_refused(written, tmp_path):
    """A flipped byte inside a chunk: the CRC check names it; nothing is returned."""
    _, _, path, _ = written
    data = bytearray(path.read_bytes())
    with open(path, "rb") as fh:
        ci = make_reader(fh).get_summary().chunk_indexes[0]
    data[ci.chunk_start_offset + ci.chunk_length - 50] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(Exception, match="chunk|CRC|corrupt|zstd|decompress"):
        archive.read_topics(bad)


@pytest.mark.parametrize("defect", ["short message", "other schema", "big-endian"])
def test_reader_refuses_messages_off_schema(tmp_path, defect):
    """A message one value short, a channel whose schema text is not this layout's, a payload in
    big-endian CDR (written by hand with mcap's Writer): each refused with a one-line reason."""
    path = tmp_path / "off.mcap"
    data = archive.encode([0.0] * len(archive.FIELDS), 0, 1)
    text = archive.schema(1)
    if defect == "short message":
        data = data[:-8]
    elif defect == "other schema":
        text = text.replace("float64 dpm ", "float64 dpmech ")
    else:
        data = b"\x00\x00\x00\x00" + data[4:]
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2")
        sid = w.register_schema(archive.SCHEMA_NAME, "ros2msg", text.encode())
        cid = w.register_channel("/x", "cdr", sid, {"design": "x", "n_areas": "1"})
        w.add_message(cid, log_time=0, data=data, publish_time=0)
        w.finish()
    assert archive.list_topics(path) == ["/x/area1"]
    with pytest.raises(ValueError, match="schema") as err:
        archive.read_topics(path)
    assert "\n" not in str(err.value)


@pytest.mark.slow
def test_foxglove_libraries_decode_every_message(written, tmp_path):
    """Foxglove's own ros2msg parser and CDR reader (tests/foxglove: @foxglove/rosmsg,
    @foxglove/rosmsg2-serialization, @mcap/core, pinned by its package-lock.json, installed with
    ``npm ci`` from the npm registry) accept the schema and decode every message to the
    trajectories' values, bit for bit. Needs node and npm; skipped, saying so, without them."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if not (node and npm):
        pytest.skip("node/npm not installed: Foxglove's decoder not run")
    _, trs, path, _ = written
    src = Path(__file__).resolve().parents[1] / "foxglove"
    work = tmp_path / "fox"
    work.mkdir()
    for name in ("package.json", "package-lock.json", "decode.mjs"):
        shutil.copy(src / name, work / name)
    inst = subprocess.run([npm, "ci", "--no-audit", "--no-fund", "--ignore-scripts"], cwd=work,
                          capture_output=True, text=True, timeout=300)
    assert inst.returncode == 0, inst.stdout + inst.stderr
    out = tmp_path / "decoded"
    out.mkdir()
    run = subprocess.run([node, "decode.mjs", str(path), str(out)], cwd=work, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    channels = [json.loads(line) for line in run.stdout.splitlines()]
    assert [c["topic"] for c in channels] == ["/published", "/integrated"]
    wire = [archive.wire_name(f) for f in archive.FIELDS]
    for c, tr in zip(channels, trs):
        assert c["areas"] == ["area1", "area2", "area3"] and c["fields"] == wire
        rows = np.fromfile(out / f"{tr.design}.f64", dtype="<f8").reshape(c["messages"], -1)
        np.testing.assert_array_equal(rows[:, 0], archive.time_ns(tr.area_frame(0)["t"].to_numpy()))
        np.testing.assert_array_equal(rows[:, 1:], archive.design_values(tr))
