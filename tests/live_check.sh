#!/usr/bin/env bash
# Checks `pf-replay run --live` with an independent client: replays a short slice of IN.mcap
# with --live on a free loopback port at --rate 10, while tests/live_check/client.mjs
# (@foxglove/ws-protocol, the Foxglove WebSocket protocol's TypeScript implementation, over
# the `ws` package) subscribes to /pf/pose and /scan and records what it receives; then every
# received message must equal the message at the same topic and log time in the file the same
# run wrote (read back with mcap-check --dump), on the expected schema, N of each topic. Then
# the same with --live and no -o (watch only): the same messages, and no file written.
#
#   bash tests/live_check.sh IN.mcap OUT_DIR
#   bash tests/live_check.sh --install    # only install the client (what .ci/prefetch runs)
#
# The npm packages are installed (pinned by tests/live_check/package-lock.json) into
# target/live-check. Exit 0 passed, or skipped with a printed reason (no node/npm, the npm
# registry unreachable, no mcap-check); 1 the check failed. MCAP_CHECK names the checker.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
install_only=""
if [ "${1:-}" = --install ]; then
  install_only=1
else
  input="${1:?usage: live_check.sh IN.mcap OUT_DIR | live_check.sh --install}"
  out="${2:?usage: live_check.sh IN.mcap OUT_DIR | live_check.sh --install}"
fi
checker="${MCAP_CHECK:-$root/../shared/tools/mcap-check/dist/mcap-check.cjs}"
client_dir="$root/target/live-check"
wanted=20

skip() {
  echo "live_check: SKIP: $*"
  exit 0
}
fail() {
  echo "live_check: FAIL: $*"
  exit 1
}

command -v node >/dev/null || skip "no node"
command -v npm >/dev/null || skip "no npm"
mkdir -p "$client_dir"
cp "$root/tests/live_check/package.json" "$root/tests/live_check/package-lock.json" \
  "$root/tests/live_check/client.mjs" "$root/tests/live_check/compare.mjs" "$client_dir/"
if [ ! -d "$client_dir/node_modules/@foxglove/ws-protocol" ]; then
  echo "live_check: installing @foxglove/ws-protocol and ws (npm ci) into $client_dir"
  if ! (cd "$client_dir" && timeout 300 npm ci --ignore-scripts --no-audit --no-fund) \
    >"$client_dir/npm.log" 2>&1; then
    skip "npm could not install the client ($(tail -n 1 "$client_dir/npm.log"))"
  fi
fi
[ -z "$install_only" ] || exit 0

[ -f "$checker" ] || skip "no mcap-check at $checker (set MCAP_CHECK)"
mkdir -p "$out"
# Absolute, since the watch-only run below works in a directory of its own.
out="$(cd "$out" && pwd)"
input="$(cd "$(dirname "$input")" && pwd)/$(basename "$input")"

cargo build --locked -q -p pf-replay
replay="$root/target/debug/pf-replay"
# serve LABEL JSONL ARGS...: runs `pf-replay run IN --live` with ARGS, connects the client
# once the replay prints its address, records what it receives to JSONL and waits for the
# replay to end (exit 0).
serve() {
  local label="$1" jsonl="$2" log="$out/$1.log"
  shift 2
  # A previous run's log would hand the loop below its address before this run's starts.
  rm -f "$log" "$jsonl"
  "$replay" run "$input" "$@" --end 30 --live=127.0.0.1:0 --rate 10 \
    --cache-dir "$out/cache" --quiet 2>"$log" &
  pid=$!
  trap 'kill "$pid" 2>/dev/null || true' EXIT
  url=""
  for _ in $(seq 1 600); do
    url="$(grep -o 'ws://[^ ]*' "$log" | head -n 1 || true)"
    [ -n "$url" ] && break
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.2
  done
  [ -n "$url" ] || { cat "$log"; fail "$label: pf-replay did not start its live view"; }
  echo "live_check: $label: the replay serves $url; connecting"
  if ! (cd "$client_dir" && node client.mjs "$url" "$jsonl" "$wanted" /pf/pose /scan); then
    cat "$log"
    fail "$label: the client did not receive $wanted messages of /pf/pose and /scan"
  fi
  rc=0
  wait "$pid" || rc=$?
  trap - EXIT
  [ "$rc" -eq 0 ] || { cat "$log"; fail "$label: pf-replay run --live exited with $rc"; }
}

rm -f "$out/file.jsonl"
serve replay "$out/live.jsonl" -o "$out/live.pf.mcap"
node "$checker" --strict --require-topic /pf/pose:foxglove.PoseInFrame \
  --require-topic /scan:foxglove.LaserScan --dump /pf/pose --dump /scan \
  "$out/live.pf.mcap" >"$out/file.jsonl" 2>"$out/mcap-check.log" ||
  { cat "$out/mcap-check.log"; fail "mcap-check refused $out/live.pf.mcap"; }
node "$client_dir/compare.mjs" "$out/live.jsonl" "$out/file.jsonl" "$wanted" \
  /pf/pose=foxglove.PoseInFrame /scan=foxglove.LaserScan ||
  fail "what the live view sent differs from the file (details above)"
# `--live` without -o: served the same, and nothing written (run in an empty directory).
watch="$out/watch-only"
rm -rf "$watch"
mkdir -p "$watch"
(cd "$watch" && serve watch-only "$out/watch.jsonl")
left="$(find "$watch" -mindepth 1 | head -n 5)"
[ -z "$left" ] || fail "--live without -o wrote files: $left"
node "$client_dir/compare.mjs" "$out/watch.jsonl" "$out/file.jsonl" "$wanted" \
  /pf/pose=foxglove.PoseInFrame /scan=foxglove.LaserScan ||
  fail "--live without -o sent other messages than the run with -o wrote (details above)"
echo "live_check: passed"
