"""MCAP archive: write, read back and decode per case, the first layout against the current one.

Run with ``make bench`` (or ``python bench/bench_archive.py [--repeat R]``). For each paper case,
the designs a reproduce archives (the printed gains, and the designs of the committed reference
``artifacts/reference/<case>/synthesis_gains.csv``: 4 in Case 1, 3 in Case 2) are simulated
once, so the archive holds what the pipeline's holds (an earlier version archived the printed
gains three times under three names, on the claim that only sample and area counts matter:
identical channels compress far better, so it understated size and zstd time, and the JSON
layout's decode); then, best of ``R`` runs each, side by side in this one process:

* v1: the first layout (one JSON message per design, area and sample; %-formatted floats,
  mcap's ``Writer.add_message``; mcap's ``iter_messages`` and one ``json.loads`` per topic),
  kept here verbatim as the reference;
* v2: the second layout (one JSON message per design and sample, msgspec structs, the
  ``FastWriter``; read back with mcap's chunk records and one msgspec decode per channel),
  kept here as the reference the CDR layout was chosen against;
* v3 with mcap's ``Writer`` (``archive.write_archive(..., writer_class=Writer)``): the CDR
  layout, the library's per-message path;
* v3: ``pipeline.simulation.archive`` as the stages run it (CDR, ``FastWriter``, its chunk reader).

"decode" is ``read_topics(path)`` (v3) of every topic, what tabulate (metrics) and figures each do;
"write + read" is the issue 9 target (<= 0.3 s a case; decode < 0.2 s). Every v2 and v3
read is checked to give the v1 frames exactly. Timings are printed, never asserted.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from itertools import chain
from operator import attrgetter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import msgspec  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import Writer  # noqa: E402

from pipeline.simulation import archive
from pipeline.simulation import simulate  # noqa: E402
from pipeline.paper.cases import load_case  # noqa: E402
from pipeline.model.design import from_frame, from_published  # noqa: E402
from pipeline.model.plant import build_plant  # noqa: E402

FIXED_PROV = {"python": "bench", "packages": {}, "git_commit": "", "git_dirty": False}
V1_TEMPLATE = ('{"timestamp":{"sec":%d,"nsec":%d},' + ",".join(f'"{f}":%r' for f in archive.FIELDS) + "}")


def v1_write(dest: Path, trajectories) -> Path:
    """The first layout's message path (metadata and attachments are the same cost in both)."""
    frames = {}
    for tr in trajectories:
        for i in range(tr.n_areas):
            frames[f"/{tr.design}/area{i + 1}"] = tr.area_frame(i)
    ns = archive.time_ns(next(iter(frames.values()))["t"].to_numpy())
    with open(dest, "wb") as fh:
        w = Writer(fh, **archive.writer_options())
        w.start(profile="")
        sid = w.register_schema("lfc.AreaSample", "jsonschema", b"{}")
        channels = [(w.register_channel(name, "json", sid, {}), f[list(archive.FIELDS)].to_numpy().tolist())
                    for name, f in frames.items()]
        for k, n in enumerate(ns.tolist()):
            for cid, values in channels:
                data = (V1_TEMPLATE % (n // 1_000_000_000, n % 1_000_000_000, *values[k])).encode()
                w.add_message(cid, log_time=n, data=data, publish_time=n, sequence=k)
        w.finish()
    return dest


def v1_read(path: Path) -> dict[str, pd.DataFrame]:
    rows, times = {}, {}
    with open(path, "rb") as fh:
        for _, ch, msg in make_reader(fh, validate_crcs=True).iter_messages(log_time_order=False):
            rows.setdefault(ch.topic, []).append(msg.data)
            times.setdefault(ch.topic, []).append(msg.log_time)
    out = {}
    for name, data in rows.items():
        df = pd.DataFrame.from_records(json.loads(b"[" + b",".join(data) + b"]"), columns=["timestamp", *archive.FIELDS])
        df.pop("timestamp")
        df.insert(0, "t", np.array(times[name]) / 1e9)
        out[name] = df
    return out


V2_AREA = msgspec.defstruct("AreaSample", [(f, float) for f in archive.FIELDS], forbid_unknown_fields=True, gc=False)
V2_STAMP = msgspec.defstruct("Time", [("sec", int), ("nsec", int)], forbid_unknown_fields=True, gc=False)


def v2_message(n_areas: int) -> type:
    return msgspec.defstruct(f"DesignSample{n_areas}", [("timestamp", V2_STAMP)] +
                             [(archive.area_key(i), V2_AREA) for i in range(n_areas)], forbid_unknown_fields=True, gc=False)


def v2_write(dest: Path, trajectories) -> Path:
    """The second layout's message path (metadata and attachments cost the same in every layout)."""
    n_areas, m = trajectories[0].n_areas, len(archive.FIELDS)
    ns = archive.time_ns(trajectories[0].area_frame(0)["t"].to_numpy()).tolist()
    msg, enc, cuts = v2_message(n_areas), msgspec.json.Encoder().encode, [(i * m, (i + 1) * m) for i in range(n_areas)]
    with open(dest, "wb") as fh:
        w = archive.FastWriter(fh, **archive.writer_options())
        w.start(profile="")
        sid = w.register_schema("lfc.DesignSample", "jsonschema", b"{}")
        channels = []
        for tr in trajectories:
            vals = archive.design_values(tr)
            data = [enc(msg(V2_STAMP(n // 1_000_000_000, n % 1_000_000_000), *[V2_AREA(*r[a:b]) for a, b in cuts]))
                    for r, n in zip(vals.tolist(), ns)]
            channels.append((w.register_channel(f"/{tr.design}", "json", sid, {"design": tr.design}), data))
        for k, n in enumerate(ns):
            for cid, data in channels:
                w.add_message(cid, log_time=n, data=data[k], publish_time=n, sequence=k)
        w.finish()
    return dest


def v2_read(path: Path, n_areas: int) -> dict[str, pd.DataFrame]:
    """The second layout's reader as it was: the pipeline's chunk walk (``archive._iter_chunks``:
    variable-size JSON records take its record-by-record path), one msgspec decode per channel."""
    dec, m = msgspec.json.Decoder(list[v2_message(n_areas)]), len(archive.FIELDS)
    pick = attrgetter(*(archive.area_key(i) for i in range(n_areas)))
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
        design = {cid: ch.metadata["design"] for cid, ch in summary.channels.items()}
        data = {cid: [] for cid in design}
        times = {cid: [] for cid in design}
        for cids, ts, payloads in archive._iter_chunks(fh, summary):
            for cid, t, p in zip(cids.tolist(), ts.tolist(), payloads):
                data[cid].append(p)
                times[cid].append(t)
    out = {}
    for cid, payloads in data.items():
        msgs = dec.decode(b"[" + b",".join(payloads) + b"]")
        vals = np.fromiter(chain.from_iterable(msgspec.structs.astuple(a) for r in msgs for a in pick(r)), dtype=float,
                           count=len(msgs) * n_areas * m).reshape(len(msgs), n_areas * m)
        t = np.array(times[cid], dtype=np.int64) / 1e9
        for i in range(n_areas):
            df = pd.DataFrame(vals[:, i * m:(i + 1) * m], columns=list(archive.FIELDS))
            df.insert(0, "t", t)
            out[archive.topic(design[cid], i)] = df
    return out


def check_equal(got: dict, ref: dict) -> None:
    assert list(got) == list(ref), (list(got), list(ref))
    for k in ref:
        assert np.array_equal(got[k].to_numpy(), ref[k].to_numpy()), k


def v1_encoders(trs, repeat: int) -> tuple[float, float]:
    """The first layout's two encoders on the same messages: json.dumps per message against the
    %-template of ``encode_fast`` (whose comment claimed 5x). Best CPU seconds of each."""
    rows = [r for tr in trs for i in range(tr.n_areas) for r in tr.area_frame(i)[list(archive.FIELDS)].to_numpy().tolist()]
    ns = list(range(len(rows)))
    keys = archive.FIELDS

    def dumps():
        return [json.dumps({"timestamp": {"sec": n // 10**9, "nsec": n % 10**9}, **dict(zip(keys, r))},
                           separators=(",", ":"), allow_nan=False).encode() for r, n in zip(rows, ns)]

    def template():
        return [(V1_TEMPLATE % (n // 10**9, n % 10**9, *r)).encode() for r, n in zip(rows, ns)]

    assert dumps() == template()
    out = []
    for fn in (dumps, template):
        best(fn, repeat)
        out.append(CPU[-1])
    return out[0], out[1]


def best(fn, repeat: int) -> tuple[float, object]:
    """Best wall time of ``repeat`` runs, and the last result. The CPU time of the same runs is
    kept in ``CPU`` (the machine is shared: CPU time shows contention that wall time hides)."""
    times, cpu, out = [], [], None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU.append(min(cpu))
    return min(times), out


CPU: list[float] = []


def archived_designs(case, plant) -> list:
    """The printed gains and the reference set's synthesised designs (a reproduce's gains.csv)."""
    ref = pd.read_csv(ROOT / "artifacts" / "reference" / case.name / "synthesis_gains.csv")
    return [from_published(case.published, plant)] + [from_frame(ref, n) for n in dict.fromkeys(ref["design"])]


def bench_case(name: str, tmp: Path, repeat: int) -> list[dict]:
    case = load_case(ROOT / "paper_cases" / f"{name}.toml")
    plant = build_plant(case.system)
    trs = [simulate.simulate(plant, d, case) for d in archived_designs(case, plant)]
    gains = tmp / "gains.csv"
    gains.write_text("design,area,matrix,row,col,value\n")
    n_msg_v1 = sum(tr.n_areas for tr in trs) * len(trs[0].t)
    rows = []
    tw, p1 = best(lambda: v1_write(tmp / "v1.mcap", trs), repeat)
    tr_, ref = best(lambda: v1_read(p1), repeat)
    rows.append({"case": name, "layout": "v1 per-area JSON, mcap Writer/reader", "messages": n_msg_v1,
                 "MB": p1.stat().st_size / 1e6, "write_s": tw, "decode_s": tr_,
                 "write_cpu_s": CPU[-2], "decode_cpu_s": CPU[-1]})
    tw, p2 = best(lambda: v2_write(tmp / "v2.mcap", trs), repeat)
    tr_, got = best(lambda: v2_read(p2, trs[0].n_areas), repeat)
    check_equal(got, ref)
    rows.append({"case": name, "layout": "v2 wide JSON msgspec, FastWriter", "messages": len(trs) * len(trs[0].t),
                 "MB": p2.stat().st_size / 1e6, "write_s": tw, "decode_s": tr_,
                 "write_cpu_s": CPU[-2], "decode_cpu_s": CPU[-1]})
    for label, cls in (("v3 CDR, mcap Writer", Writer), ("v3 CDR, FastWriter (pipeline)", archive.FastWriter)):
        tw, p2 = best(lambda: archive.write_archive(tmp / "v3.mcap", case, trs, gains, prov=FIXED_PROV,
                                                    writer_class=cls), repeat)
        tr_, got = best(lambda: archive.read_topics(p2), repeat)
        check_equal(got, ref)
        rows.append({"case": name, "layout": label, "messages": len(trs) * len(trs[0].t),
                     "MB": p2.stat().st_size / 1e6, "write_s": tw, "decode_s": tr_,
                     "write_cpu_s": CPU[-2], "decode_cpu_s": CPU[-1]})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="lfc-bench-archive-") as tmp:
        for name in ("case1", "case2"):
            rows += bench_case(name, Path(tmp), args.repeat)
        case = load_case(ROOT / "paper_cases" / "case1.toml")
        plant = build_plant(case.system)
        trs = [simulate.simulate(plant, d, case) for d in archived_designs(case, plant)]
        t_dumps, t_tmpl = v1_encoders(trs, args.repeat)
        n_v1 = sum(tr.n_areas for tr in trs) * len(trs[0].t)
    df = pd.DataFrame(rows)
    df["write+read_s"] = df["write_s"] + df["decode_s"]
    import os
    print(f"archive per case, best of {args.repeat} wall and CPU (v2 and v3 reads checked equal to v1's frames); "
          f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs:")
    with pd.option_context("display.width", 160, "display.max_colwidth", 40):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.3f}"))
    print(f"v1 encoders, case1's {n_v1:,} messages, CPU: json.dumps {t_dumps:.3f} s, encode_fast template "
          f"{t_tmpl:.3f} s ({t_dumps / t_tmpl:.2f}x; the old comment said 5x)")
    df["write+read_cpu_s"] = df["write_cpu_s"] + df["decode_cpu_s"]
    for name, g in df.groupby("case", sort=False):
        v1, v2, v3 = g.iloc[0], g.iloc[1], g.iloc[-1]
        for sfx, what in (("_s", "wall"), ("_cpu_s", "CPU")):
            a, b, c = (v[f"write+read{sfx}"] for v in (v1, v2, v3))
            print(f"{name} {what}: write+read v1 {a:.3f} s, v2 JSON {b:.3f} s, v3 CDR {c:.3f} s "
                  f"({b / c:.1f}x v2; target <= 0.3 s); decode v1 {v1[f'decode{sfx}']:.3f} s, "
                  f"v2 {v2[f'decode{sfx}']:.3f} s, v3 {v3[f'decode{sfx}']:.3f} s (target < 0.2 s)")


if __name__ == "__main__":
    main()
