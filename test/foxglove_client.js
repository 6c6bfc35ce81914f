// Copyright 2026 The shimmy_ros authors
//
// Licensed under the Apache License, Version 2.0 (the "License");
// you may not use this file except in compliance with the License.
// You may obtain a copy of the License at
//
//     http://www.apache.org/licenses/LICENSE-2.0
//
// Unless required by applicable law or agreed to in writing, software
// distributed under the License is distributed on an "AS IS" BASIS,
// WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
// See the License for the specific language governing permissions and
// limitations under the License.

// A Foxglove WebSocket client that is not ours, for the tests: @foxglove/ws-protocol's
// FoxgloveClient over `ws`, schemas parsed by @foxglove/rosmsg, CDR decoded by
// @foxglove/rosmsg2-serialization. Foxglove's playback messages (not in ws-protocol 0.8) are
// written and read here from the protocol's layout.
//
//   node foxglove_client.js URL 'PLAN'
//
// PLAN is a JSON list of steps run in order:
//   {"op": "subscribe", "topics": [...]}          subscribe to these channels (once
//                                                 advertised: at most "s", 30 s)
//   {"op": "sleep", "s": 5}
//   {"op": "waitFor", "topic": "/joint_states", "s": 20}   until one of its messages came
//   {"op": "getParameters", "names": [...], "id": "g1"}
//   {"op": "setParameters", "parameters": [{"name": ..., "value": ..., "type": ...}], "id": "s1"}
//   {"op": "subscribeParameterUpdates", "names": [...]}
//   {"op": "waitForParameter", "name": "/plant.k", "value": 65000, "s": 30}   until an update
//                                                 with that value was pushed
//   {"op": "callService", "name": "/plant/reset", "request": {}}   (or "hex": CDR bytes)
//   {"op": "waitForResponse", "name": "/plant/reset", "s": 10}   until a call of it answered
//   {"op": "sendText", "text": "..."} / {"op": "sendBinary", "hex": "..."}
//   {"op": "playback", "command": "play"|"pause", "speed": 2, "seek": "NS"|null, "id": "p1"}
//   {"op": "stall"} / {"op": "resume"}              stop (start again) reading the socket
//   {"op": "sendHuge", "mb": 80}                    one text message of that size
//   {"op": "quiet", "topics": [...]}                count these topics' messages, print none:
//                                                 "done" then has, per topic, the number of
//                                                 each step between log times ("steps", ns)
//   {"op": "count"}                                 print the messages received per topic
// Each event is one JSON line on stdout: {"ev": "message", "topic", "t", "msg"} (t: the log
// time in ns, as a string), "advertise", "parameterValues", "status", "serviceResponse",
// "serviceFailure", "time", "playbackState", "error", "counts", "done".
'use strict';
const WebSocket = require('ws');
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader, MessageWriter } = require('@foxglove/rosmsg2-serialization');

const [url, planText] = process.argv.slice(2);
const plan = JSON.parse(planText);
const quiet = new Set(plan.filter((s) => s.op === 'quiet').flatMap((s) => s.topics));
const out = (obj) => process.stdout.write(JSON.stringify(obj, (k, v) => {
  if (typeof v === 'bigint') {
    return v.toString();
  }
  return ArrayBuffer.isView(v) ? Array.from(v) : v;   // float64[] decode to Float64Array
}) + '\n');

const ws = new WebSocket(url, ['foxglove.sdk.v1']);
const client = new FoxgloveClient({ ws });
const channels = new Map();      // topic -> channel
const readers = new Map();       // subscription id -> {topic, reader}
const services = new Map();      // name -> service
const counts = {};
const pushed = new Map();        // parameter -> the last value pushed to this client
const steps = {};                // quiet topic -> {last: log time, of: {step (ns): how many}}
let callId = 1;
const serviceNames = new Map();  // call id -> service name
const answered = new Map();      // service name -> responses received

client.on('error', (e) => {
  const message = String(e && e.message || e);
  if (!/opcode in binary message: 5$/.test(message)) {   // playback state: read below
    out({ ev: 'error', message });
  }
});
client.on('advertise', (list) => {
  for (const ch of list) {
    channels.set(ch.topic, ch);
  }
  out({ ev: 'advertise', channels: list.map((c) => ({ id: c.id, topic: c.topic,
    encoding: c.encoding, schemaName: c.schemaName, schemaEncoding: c.schemaEncoding,
    schemaParses: (() => { try { parse(c.schema, { ros2: true }); return true; }
      catch (e) { return String(e); } })() })) });
});
client.on('advertiseServices', (list) => {
  for (const s of list) {
    services.set(s.name, s);
  }
  out({ ev: 'advertiseServices', services: list.map((s) => s.name) });
});
client.on('message', ({ subscriptionId, timestamp, data }) => {
  const sub = readers.get(subscriptionId);
  if (!sub) {
    return;
  }
  counts[sub.topic] = (counts[sub.topic] || 0) + 1;
  if (quiet.has(sub.topic)) {
    const s = steps[sub.topic] || (steps[sub.topic] = { last: null, of: {} });
    if (s.last !== null) {
      const step = (timestamp - s.last).toString();
      s.of[step] = (s.of[step] || 0) + 1;
    }
    s.last = timestamp;
    return;
  }
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  let msg;
  try {
    msg = sub.reader.readMessage(bytes);
  } catch (e) {
    out({ ev: 'error', message: `decode ${sub.topic}: ${e}` });
    return;
  }
  out({ ev: 'message', topic: sub.topic, t: timestamp, msg });
});
client.on('parameterValues', (e) => {
  if (e.id === undefined) {
    for (const p of e.parameters) {
      pushed.set(p.name, p.value);
    }
  }
  out({ ev: 'parameterValues', id: e.id, parameters: e.parameters });
});
client.on('status', (e) => out({ ev: 'status', level: e.level, message: e.message }));
client.on('time', (e) => out({ ev: 'time', t: e.timestamp }));
client.on('serviceCallResponse', (e) => {
  const name = serviceNames.get(e.callId);
  const s = services.get(name);
  let msg = null;
  try {
    const defs = parse(s.response ? s.response.schema : s.responseSchema, { ros2: true });
    msg = new MessageReader(defs).readMessage(
      new Uint8Array(e.data.buffer, e.data.byteOffset, e.data.byteLength));
  } catch (err) {
    msg = { decodeError: String(err) };
  }
  answered.set(name, (answered.get(name) || 0) + 1);
  out({ ev: 'serviceResponse', name, encoding: e.encoding, msg });
});
client.on('serviceCallFailure', (e) => out({ ev: 'serviceFailure',
  name: serviceNames.get(e.callId), message: e.message }));
ws.on('message', (data, isBinary) => {   // what ws-protocol 0.8 does not know: playback
  const b = isBinary ? Buffer.from(data) : null;
  if (b && b[0] === 5) {   // op, status u8, time u64, speed f32, seek u8, id
    const n = b.readUInt32LE(15);
    out({ ev: 'playbackState', status: b.readUInt8(1), t: b.readBigUInt64LE(2),
      speed: b.readFloatLE(10), didSeek: b.readUInt8(14) === 1,
      id: b.subarray(19, 19 + n).toString() });
  }
});
ws.on('close', (code, reason) => out({ ev: 'close', code, reason: String(reason) }));

const sleep = (s) => new Promise((r) => setTimeout(r, 1000 * s));

async function waitFor(pred, s) {
  const end = Date.now() + 1000 * s;
  while (!pred() && Date.now() < end) {
    await sleep(0.02);
  }
  return pred();
}

function playbackRequest(step) {
  const id = Buffer.from(step.id || 'p');
  const b = Buffer.alloc(1 + 1 + 4 + 1 + 8 + 4 + id.length);
  let o = b.writeUInt8(3, 0);                       // opcode: playback control request
  o = b.writeUInt8(step.command === 'pause' ? 1 : 0, o);
  o = b.writeFloatLE(step.speed || 1.0, o);
  o = b.writeUInt8(step.seek != null ? 1 : 0, o);
  o = b.writeBigUInt64LE(BigInt(step.seek != null ? step.seek : 0), o);
  o = b.writeUInt32LE(id.length, o);
  id.copy(b, o);
  return b;
}

async function run() {
  await new Promise((resolve, reject) => {
    ws.once('open', resolve);
    ws.once('error', reject);
  });
  for (const step of plan) {
    switch (step.op) {
      case 'subscribe':
        if (!await waitFor(() => step.topics.every((t) => channels.has(t)), step.s || 30)) {
          out({ ev: 'error', message: `not advertised: ${step.topics.filter(
            (t) => !channels.has(t))}` });
        }
        for (const topic of step.topics.filter((t) => channels.has(t))) {
          const ch = channels.get(topic);
          const reader = ch.encoding === 'json'   // Foxglove's own schemas (the 3D panel's)
            ? { readMessage: (bytes) => JSON.parse(Buffer.from(bytes).toString()) }
            : new MessageReader(parse(ch.schema, { ros2: true }));
          readers.set(client.subscribe(ch.id), { topic, reader });
        }
        break;
      case 'sleep':
        await sleep(step.s);
        break;
      case 'waitFor': {   // until a message of the topic has come, at most s seconds
        const end = Date.now() + 1000 * step.s;
        while (!counts[step.topic] && Date.now() < end) {
          await sleep(0.02);
        }
        break;
      }
      case 'waitForResponse':
        await waitFor(() => answered.get(step.name), step.s);
        break;
      case 'waitForParameter':
        await waitFor(() => pushed.get(step.name) === step.value, step.s);
        break;
      case 'getParameters':
        client.getParameters(step.names || [], step.id);
        break;
      case 'setParameters':
        client.setParameters(step.parameters, step.id);
        break;
      case 'subscribeParameterUpdates':
        client.subscribeParameterUpdates(step.names);
        break;
      case 'callService': {
        await waitFor(() => services.has(step.name), 10);
        const s = services.get(step.name);
        if (!s) {
          out({ ev: 'error', message: `no service ${step.name}` });
          break;
        }
        const id = callId++;
        serviceNames.set(id, step.name);
        // as the Service Call panel does: the request (JSON) written in the request schema
        const bytes = step.request !== undefined
          ? new MessageWriter(parse(s.request.schema, { ros2: true })).writeMessage(step.request)
          : Uint8Array.from(Buffer.from(step.hex || '', 'hex'));
        client.sendServiceCallRequest({ serviceId: s.id, callId: id, encoding: 'cdr',
          data: new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength) });
        break;
      }
      case 'sendText':
        ws.send(step.text);
        break;
      case 'sendBinary':
        ws.send(Buffer.from(step.hex, 'hex'));
        break;
      case 'playback':
        ws.send(playbackRequest(step));
        break;
      case 'stall':
        ws._socket.pause();   // the kernel's buffers fill; the server's backlog for us too
        break;
      case 'resume':
        ws._socket.resume();
        break;
      case 'sendHuge':
        ws.send('y'.repeat(step.mb * 1024 * 1024));
        break;
      case 'count':
        out({ ev: 'counts', counts });
        break;
      case 'quiet':
        break;
      default:
        out({ ev: 'error', message: `unknown step ${step.op}` });
    }
  }
  out({ ev: 'done', counts, steps: Object.fromEntries(
    Object.entries(steps).map(([topic, s]) => [topic, s.of])) });
  ws.close();
  // exit once stdout has taken every line: to a pipe that a busy reader has let fill, the
  // writes are queued, and an exit before they drain cuts the last lines off
  setTimeout(() => process.stdout.write('', () => process.exit(0)), 200);
}

run().catch((e) => {
  out({ ev: 'error', message: String(e && e.stack || e) });
  process.stdout.write('', () => process.exit(1));
});
