// Read an MCAP recording with Foxglove's own libraries (@mcap/core, @foxglove/rosmsg2-serialization):
//   cd tools && npm install @mcap/core @foxglove/rosmsg @foxglove/rosmsg2-serialization fzstd
//   node tools/foxglove_check.mjs runs/shimmy_<date>_<time>.mcap
// Prints the profile and the decoded message count per topic; throws on anything it cannot parse.
import { McapIndexedReader } from "@mcap/core";
import { parse } from "@foxglove/rosmsg";
import { MessageReader } from "@foxglove/rosmsg2-serialization";
import { decompress } from "fzstd";
import { open } from "node:fs/promises";
const path = process.argv[2];
const fh = await open(path, "r");
const readable = { size: async () => BigInt((await fh.stat()).size),
  read: async (offset, length) => { const b = Buffer.alloc(Number(length)); await fh.read(b, 0, Number(length), Number(offset)); return new Uint8Array(b); } };
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: { zstd: (buf, size) => decompress(buf, new Uint8Array(Number(size))) } });
console.log("profile", reader.header.profile);
const readers = new Map();
for (const [id, ch] of reader.channelsById) {
  const s = reader.schemasById.get(ch.schemaId);
  readers.set(id, new MessageReader(parse(new TextDecoder().decode(s.data), { ros2: true })));
}
const counts = {}; let n = 0;
for await (const m of reader.readMessages()) {
  const ch = reader.channelsById.get(m.channelId);
  const msg = readers.get(m.channelId).readMessage(m.data);
  counts[ch.topic] = (counts[ch.topic] ?? 0) + 1; n++;
  if (n === 1 && ch.topic === "/joint_states") console.log(msg.name);
}
console.log(n, counts);
