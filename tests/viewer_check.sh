#!/usr/bin/env bash
# Opens MCAP files the way a person would, in the Lichtblick web app in headless Chromium
# (../shared/tools/viewer-check), each with its layout, seeks to 20, 60 and 120 s, and fails
# on anything the viewer reports: an alert, a 3D panel settings (topic) error, a panel log
# line other than the two the viewer always logs while loading, a console error, an uncaught
# page error. Screenshots go to OUT_DIR: the check cannot judge them, a person must look.
#
#   bash tests/viewer_check.sh OUT_DIR FILE.mcap:LAYOUT.json [FILE.mcap:LAYOUT.json ...]
#   bash tests/viewer_check.sh --install    # only Chromium and the viewer (what .ci/prefetch runs)
#
# Exit 0 all clean, or skipped with a printed reason (no viewer-check tool, no Node.js, no
# Python 3, Chromium neither installed nor installable); 1 the viewer reported something or
# the check failed. VIEWER_CHECK (the tool folder) and CHROMIUM are passed on; VIEWER_CHECK_HOME
# (the unpacked viewer, kept between runs) defaults to target/viewer-check-home.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
tool="${VIEWER_CHECK:-$root/../shared/tools/viewer-check}"
usage="usage: viewer_check.sh OUT_DIR FILE.mcap:LAYOUT.json ... | viewer_check.sh --install"
out="${1:?$usage}"
shift
# --install: only install Chromium and set up the viewer (what .ci/prefetch runs).
install_only=""
if [ "$out" = --install ]; then
  install_only=1
  mkdir -p "$root/target"
  out="$root/target/viewer-check-install"
fi

skip() {
  echo "viewer-check: SKIP: $*"
  exit 0
}

[ -f "$tool/check.sh" ] || skip "no viewer-check tool at $tool (set VIEWER_CHECK)"
command -v node >/dev/null || skip "no node"
command -v python3 >/dev/null || skip "no python3"
if [ -z "${CHROMIUM:-}" ] && ! command -v chromium >/dev/null; then
  echo "viewer-check: installing Chromium (apt-get install -y chromium; may take a minute)"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo -n"
  if ! { timeout 600 $sudo apt-get update -qq && timeout 600 $sudo apt-get install -y -qq chromium; } \
    >"$out.apt.log" 2>&1; then
    skip "Chromium could not be installed ($(tail -n 1 "$out.apt.log"))"
  fi
fi

# One unpacked viewer and node_modules for every check (the tool sets it up once, under a lock).
export VIEWER_CHECK_HOME="${VIEWER_CHECK_HOME:-$root/target/viewer-check-home}"
if [ -n "$install_only" ]; then
  exec bash "$tool/check.sh" --setup
fi
mkdir -p "$out"
# The checks run side by side: each mostly waits for the viewer to settle after a seek (19 CPU s
# in 88 s of wall for two files one after the other).
names=() pids=()
for pair in "$@"; do
  mcap="${pair%%:*}"
  layout="${pair#*:}"
  name="$(basename "$mcap" .mcap).$(basename "$layout" .json)"
  echo "== viewer-check $mcap with $layout"
  bash "$tool/check.sh" "$mcap" --layout "$layout" --times 20,60,120 --out "$out" \
    --prefix "$name" --crop3d >"$out/$name.log" 2>&1 &
  names+=("$name") pids+=($!)
done
failed=0
for i in "${!names[@]}"; do
  name="${names[$i]}"
  if ! wait "${pids[$i]}"; then
    tail -n 20 "$out/$name.log"
    echo "viewer-check: FAIL: $name did not load or a seek failed (log: $out/$name.log)"
    failed=1
    continue
  fi
  if ! python3 - "$out/$name-report.json" <<'EOF'
import json, re, sys

report = json.load(open(sys.argv[1]))
problems = []
alerts = report.get("alerts") or ""
if "No alerts found" not in alerts:
    problems.append("alerts: " + alerts.replace("\n", " | "))
problems += ["3D panel settings error: " + str(e) for e in report.get("settingsErrors") or []]
problems += ["page error: " + str(e) for e in report.get("pageErrors") or []]
problems += [
    "console error: " + c.get("text", "")
    for c in report.get("console") or []
    if c.get("type") == "error"
]
# The viewer always logs these while it loads (viewer-check README); anything else counts.
benign = re.compile(r"\[general > followTf\] (No coordinate frames found|Frame \S+ not found)$")
stamp = re.compile(r"^\d+/\d+/\d+, \d+:\d+:\d+ [AP]M$")
for panel in report.get("panelLogs") or []:
    for line in (panel.get("text") or "").splitlines()[1:]:
        line = line.strip()
        if line and not stamp.match(line) and not benign.search(line):
            problems.append("panel log: " + line)
shots = [s["desc"] for s in report.get("screenshots") or [] if s["desc"].startswith("seek")]
for p in problems:
    print("  " + p)
print(f"  {len(shots)} seeks ({'; '.join(shots)}), {len(problems)} problems")
sys.exit(1 if problems or len(shots) < 3 else 0)
EOF
  then
    echo "viewer-check: FAIL: the viewer reported problems with $name (log: $out/$name.log)"
    failed=1
  fi
done
[ "$failed" -eq 0 ] && echo "viewer-check: clean; screenshots in $out (look at them)"
exit "$failed"
