// An independent Foxglove WebSocket client (@foxglove/ws-protocol over the `ws` package) for
// tests/live_check.sh: connects to URL, subscribes to each TOPIC as the server advertises it,
// and writes every message it receives as a JSON line {topic, schema_name, log_time_ns,
// message} to OUT.jsonl until it has N messages of every topic; then it disconnects.
// Every channel must be advertised before the first message arrives: pf-replay makes all its
// channels before it listens (src/run/live.rs explains the race this avoids), so a channel
// advertised later means that guarantee broke.
//
//   node client.mjs URL OUT.jsonl N TOPIC [TOPIC ...]
//
// Exit 0 done; 1 timed out, closed early or a payload that is not JSON.
import { writeFileSync } from "node:fs";
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, out, nText, ...topics] = process.argv.slice(2);
const wanted = Number(nText);
if (!url || !out || !(wanted > 0) || topics.length === 0) {
  console.error("usage: node client.mjs URL OUT.jsonl N TOPIC [TOPIC ...]");
  process.exit(2);
}
const timeoutSecs = Number(process.env.LIVE_CHECK_TIMEOUT_SECS ?? 120);

// The foxglove crate's server (0.25) accepts only the subprotocol name "foxglove.sdk.v1" (the
// same protocol renamed); this package names "foxglove.websocket.v1". Offer both, as Foxglove
// and Lichtblick do.
const client = new FoxgloveClient({
  ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"]),
});
const bySubscription = new Map();
const counts = Object.fromEntries(topics.map((t) => [t, 0]));
const lines = [];
const decoder = new TextDecoder();
let done = false;

function finish(code, why) {
  if (done) return;
  done = true;
  writeFileSync(out, lines.join("\n") + (lines.length ? "\n" : ""));
  const summary = topics.map((t) => `${t} ${counts[t]}`).join(", ");
  console.error(`live client: ${why}; received ${summary}`);
  if (code !== 0) console.error(`live client: advertised ${[...advertised].join(", ")}`);
  client.close();
  process.exit(code);
}

const advertised = new Set();
let messagesSeen = 0;
client.on("advertise", (channels) => {
  if (messagesSeen > 0) {
    const late = channels.map((c) => c.topic).join(", ");
    finish(1, `${late} advertised after ${messagesSeen} messages (all channels must exist first)`);
    return;
  }
  for (const channel of channels) {
    advertised.add(`${channel.topic} (${channel.schemaName})`);
    if (topics.includes(channel.topic)) {
      bySubscription.set(client.subscribe(channel.id), channel);
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  messagesSeen += 1;
  const channel = bySubscription.get(subscriptionId);
  if (!channel) return;
  let message;
  try {
    message = JSON.parse(decoder.decode(data));
  } catch (e) {
    lines.push(JSON.stringify({ topic: channel.topic, error: String(e) }));
    finish(1, `a ${channel.topic} payload is not JSON (${e})`);
    return;
  }
  lines.push(
    JSON.stringify({
      topic: channel.topic,
      schema_name: channel.schemaName,
      log_time_ns: timestamp.toString(),
      message,
    }),
  );
  counts[channel.topic] += 1;
  if (topics.every((t) => counts[t] >= wanted)) finish(0, "done");
});
client.on("error", (e) => finish(1, `connection error: ${e?.message ?? e}`));
client.on("close", () => finish(1, "the server closed the connection early"));
setTimeout(() => finish(1, `timed out after ${timeoutSecs} s`), timeoutSecs * 1000);
