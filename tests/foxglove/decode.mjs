// Decode an MCAP archive with the libraries Foxglove itself uses for ROS 2 data: @mcap/core (the
// file), @foxglove/rosmsg (the ros2msg schema text; it throws on a line or field name it refuses)
// and @foxglove/rosmsg2-serialization (CDR). Writes, per channel, <out>/<topic>.f64: little-endian
// float64 rows [log time in ns, area1 fields..., areaN fields...] in the schema's field order,
// and prints one JSON line per channel. Used by tests/test_archive.py (slow marker).
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import zstd from "@foxglove/wasm-zstd";
import { open } from "node:fs/promises";
import { writeFileSync } from "node:fs";

await zstd.isLoaded;
const [path, outDir] = process.argv.slice(2);
const fh = await open(path, "r");
const reader = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(fh),
  decompressHandlers: { zstd: (buf, size) => zstd.decompress(buf, Number(size)) },
});
const chans = new Map();
for (const [id, ch] of reader.channelsById) {
  const sch = reader.schemasById.get(ch.schemaId);
  const defs = parse(new TextDecoder().decode(sch.data), { ros2: true });
  const root = defs[0].definitions;
  const areas = root.filter((f) => f.isComplex && f.type !== "time").map((f) => f.name);
  const fields = defs.find((d) => d.name === root.find((f) => f.name === areas[0]).type).definitions.map((f) => f.name);
  chans.set(id, { topic: ch.topic, reader: new MessageReader(defs), areas, fields, rows: [] });
}
for await (const msg of reader.readMessages()) {
  const c = chans.get(msg.channelId);
  const m = c.reader.readMessage(msg.data);
  const stamp = BigInt(m.timestamp.sec) * 1000000000n + BigInt(m.timestamp.nsec ?? m.timestamp.nanosec);
  if (stamp !== msg.logTime || msg.publishTime !== msg.logTime) {
    throw new Error(`${c.topic}: timestamp ${stamp}, log time ${msg.logTime}, publish time ${msg.publishTime}`);
  }
  c.rows.push([Number(msg.logTime), ...c.areas.flatMap((a) => c.fields.map((f) => m[a][f]))]);
}
await fh.close();
for (const c of chans.values()) {
  const flat = Float64Array.from(c.rows.flat());
  writeFileSync(`${outDir}/${c.topic.replace(/^\//, "")}.f64`, Buffer.from(flat.buffer));
  console.log(JSON.stringify({ topic: c.topic, messages: c.rows.length, areas: c.areas, fields: c.fields }));
}
