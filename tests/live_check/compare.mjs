// Compares what the live client received (client.mjs's JSON lines) with the file the same run
// wrote (mcap-check --dump lines {topic, log_time_ns, message}): every received message must be
// in the file, on the same topic at the same log time, with equal content, on the expected
// schema; and at least N of every topic must have been received.
//
//   node compare.mjs LIVE.jsonl FILE.jsonl N TOPIC=SCHEMA [TOPIC=SCHEMA ...]
import { readFileSync } from "node:fs";
import { isDeepStrictEqual } from "node:util";

const [liveFile, fileFile, nText, ...pairs] = process.argv.slice(2);
const wanted = Number(nText);
const schemas = Object.fromEntries(pairs.map((p) => p.split("=")));
const read = (f) =>
  readFileSync(f, "utf8")
    .split("\n")
    .filter((l) => l.trim())
    .map((l) => JSON.parse(l));

// mcap-check prints log_time_ns as a bare JSON number, which JSON.parse would round to a
// double (ns since 1970 need 61 bits): take its digits from the text.
const file = new Map();
for (const line of readFileSync(fileFile, "utf8").split("\n")) {
  if (!line.trim()) continue;
  const r = JSON.parse(line);
  const time = /"log_time_ns":(\d+)/.exec(line)?.[1];
  const key = `${r.topic} ${time}`;
  if (!file.has(key)) file.set(key, []);
  file.get(key).push(r.message);
}
const problems = [];
const matched = Object.fromEntries(Object.keys(schemas).map((t) => [t, 0]));
for (const r of read(liveFile)) {
  if (!(r.topic in schemas)) continue;
  if (r.schema_name !== schemas[r.topic]) {
    problems.push(`${r.topic}: schema ${r.schema_name}, expected ${schemas[r.topic]}`);
    continue;
  }
  const candidates = file.get(`${r.topic} ${r.log_time_ns}`) ?? [];
  if (candidates.length === 0) {
    problems.push(`${r.topic} at ${r.log_time_ns} ns: not in the file`);
  } else if (!candidates.some((m) => isDeepStrictEqual(m, r.message))) {
    problems.push(`${r.topic} at ${r.log_time_ns} ns: differs from the file's message`);
  } else {
    matched[r.topic] += 1;
  }
}
for (const [topic, n] of Object.entries(matched)) {
  if (n < wanted) problems.push(`${topic}: ${n} messages matched, wanted ${wanted}`);
}
for (const p of problems.slice(0, 20)) console.error(`  ${p}`);
const summary = Object.entries(matched)
  .map(([t, n]) => `${t} ${n}`)
  .join(", ");
console.error(`live compare: matched ${summary}; ${problems.length} problems`);
process.exit(problems.length ? 1 : 0);
