#!/usr/bin/env bash
# Reads our ROS 2 outputs back with an independent reader, the Python `rosbags` library, and
# checks their values:
#   1. `robotlog2mcap --profile ros2` on the first 400 lines of robotdata1.log (with wean.dat):
#      every /scan equals its `L` line (cm -> m, float32), every /odom its `O` line, the raw
#      lines come back as std_msgs/String, /map is 800 x 800 with values -1..100, and /map and
#      /tf_static are offered TRANSIENT_LOCAL (what `ros2 bag play` latches).
#   2. `pf-replay run --profile ros2` on a 15 s simulated recording: /amcl_pose equals the JSON
#      profile's /pf/pose (as mcap-check --dump prints it), /particle_cloud weights sum to 1,
#      /tf holds map -> odom and odom -> base_link.
# Needs python3 (and node for step 2's JSON side): uses $ROSBAGS_PYTHON if set, else installs
# rosbags from PyPI into target/rosbags-venv. Exits 0 with a SKIP line when that is
# impossible (step 1 also skips without the Wean data outside CI), 1 when a value disagrees,
# 2 when the Rust side fails.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/rosbags_read.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
cd "$ROOT"

skip() {
    echo "rosbags_read: SKIP: $*"
    exit 0
}

# --- Python with rosbags -------------------------------------------------------------------
PY="${ROSBAGS_PYTHON:-}"
if [ -z "$PY" ] || ! "$PY" -c "import rosbags" >/dev/null 2>&1; then
    command -v python3 >/dev/null 2>&1 || skip "python3 not found"
    VENV="$ROOT/target/rosbags-venv"
    if ! "$VENV/bin/python" -c "import rosbags" >/dev/null 2>&1; then
        echo "rosbags_read: installing rosbags into $VENV..."
        python3 -m venv "$VENV" >/dev/null 2>&1 || skip "python3 -m venv failed"
        "$VENV/bin/pip" install --quiet rosbags >"$WORK/pip.log" 2>&1 ||
            skip "pip install rosbags failed ($(tail -n 1 "$WORK/pip.log"))"
    fi
    PY="$VENV/bin/python"
    "$PY" -c "import rosbags" >/dev/null 2>&1 || skip "rosbags does not import after install"
fi
echo "rosbags_read: rosbags $("$PY" -c 'from importlib.metadata import version; print(version("rosbags"))') with $PY"

# --- Rust side -----------------------------------------------------------------------------
cargo build --quiet --locked -p robotlog2mcap -p pf-replay ||
    { echo "rosbags_read: cargo build failed" >&2; exit 2; }
TARGET="$(cargo metadata --format-version 1 --no-deps |
    "$PY" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
BIN="$TARGET/debug"
CHECKER="${MCAP_CHECK:-$ROOT/../shared/tools/mcap-check/dist/mcap-check.cjs}"

WEAN="${PF_WEAN_DIR:-$ROOT/../shared/data/wean}"
if [ -f "$WEAN/robotdata1.log" ] && [ -f "$WEAN/wean.dat" ]; then
    head -n 400 "$WEAN/robotdata1.log" >"$WORK/slice.log"
    "$BIN/robotlog2mcap" "$WORK/slice.log" --map "$WEAN/wean.dat" --profile ros2 \
        -o "$WORK/slice.ros2.mcap" --quiet || { echo "rosbags_read: convert failed" >&2; exit 2; }
    "$PY" - "$WORK/slice.log" "$WORK/slice.ros2.mcap" <<'PYEOF'
import sys
from pathlib import Path
import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

log, bag = Path(sys.argv[1]), Path(sys.argv[2])
lines = log.read_text().splitlines()
scans = [l.split() for l in lines if l.startswith("L ")]
odoms = [l.split() for l in lines if l.startswith("O ")]
store = get_typestore(Stores.ROS2_JAZZY)
seen = {}
with AnyReader([bag], default_typestore=store) as reader:
    for c in reader.connections:
        if c.topic in ("/map", "/tf_static"):
            qos = c.ext.offered_qos_profiles
            assert qos and qos[0].durability.name == "TRANSIENT_LOCAL", (c.topic, qos)
    for c, t, raw in reader.messages():
        m = reader.deserialize(raw, c.msgtype)
        i = seen.get(c.topic, 0)
        seen[c.topic] = i + 1
        if c.topic == "/scan":
            f = scans[i]
            want = np.array([float(v) / 100.0 for v in f[7:187]], dtype=np.float32)
            assert np.array_equal(m.ranges, want), (i, m.ranges[:5], want[:5])
            stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            assert abs(stamp - float(f[187]) * 1e9) < 2, (i, stamp, f[187])
            assert m.header.frame_id == "laser" and len(m.ranges) == 180
        elif c.topic == "/odom":
            f = odoms[i]
            p = m.pose.pose.position
            assert (p.x, p.y) == (float(f[1]) / 100.0, float(f[2]) / 100.0), (i, p, f)
            assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
        elif c.topic == "/robotlog/laser":
            assert m.data.split() == scans[i], i
        elif c.topic == "/map":
            assert (m.info.width, m.info.height) == (800, 800), m.info
            assert m.data.min() >= -1 and m.data.max() <= 100
            assert abs(m.info.resolution - 0.1) < 1e-7
assert seen.get("/scan") == len(scans) and seen.get("/odom") == len(odoms), seen
assert seen.get("/map") == 1 and seen.get("/tf_static", 0) >= 1, seen
print(f"rosbags_read: converted slice OK: {len(scans)} scans, {len(odoms)} odometry, /map, "
      f"/tf {seen.get('/tf')}, read by rosbags equal to the log")
PYEOF
elif [ "${CI:-}" = "true" ]; then
    echo "rosbags_read: the Wean data is missing under CI ($WEAN)" >&2
    exit 1
else
    echo "rosbags_read: SKIP step 1: no Wean data at $WEAN"
fi

command -v node >/dev/null 2>&1 && [ -f "$CHECKER" ] || skip "step 2 needs node and $CHECKER"
"$BIN/pf-replay" simulate --map data/demo/demo_map.dat -o "$WORK/sim.mcap" --seed 3 \
    --duration 15 >/dev/null || { echo "rosbags_read: simulate failed" >&2; exit 2; }
for profile in json ros2; do
    "$BIN/pf-replay" run "$WORK/sim.mcap" -o "$WORK/run.$profile.mcap" --seed 4 --particles 300 \
        --profile "$profile" --quiet --cache-dir "$TARGET/pf-test-range-tables" ||
        { echo "rosbags_read: pf-replay run --profile $profile failed" >&2; exit 2; }
done
node "$CHECKER" --dump /pf/pose "$WORK/run.json.mcap" >"$WORK/pose.jsonl" 2>/dev/null
"$PY" - "$WORK/run.ros2.mcap" "$WORK/pose.jsonl" <<'PYEOF'
import json, math, sys
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

bag, dump = Path(sys.argv[1]), Path(sys.argv[2])
want = [json.loads(l) for l in dump.read_text().splitlines()]
store = get_typestore(Stores.ROS2_JAZZY)
# nav2_msgs is not in rosbags' stores: register it from its .msg definitions.
store.register(get_types_from_msg("geometry_msgs/Pose pose\nfloat64 weight\n", "nav2_msgs/msg/Particle"))
store.register(get_types_from_msg("std_msgs/Header header\nnav2_msgs/Particle[] particles\n",
                                  "nav2_msgs/msg/ParticleCloud"))
poses, clouds, tfs = [], 0, 0
with AnyReader([bag], default_typestore=store) as reader:
    for c, t, raw in reader.messages():
        m = reader.deserialize(raw, c.msgtype)
        if c.topic == "/amcl_pose":
            poses.append((t, m))
        elif c.topic == "/particle_cloud":
            total = sum(p.weight for p in m.particles)
            assert abs(total - 1.0) < 1e-6 and m.header.frame_id == "map", total
            clouds += 1
        elif c.topic == "/tf":
            pairs = [(x.header.frame_id, x.child_frame_id) for x in m.transforms]
            assert pairs == [("map", "odom"), ("odom", "base_link")], pairs
            tfs += 1
assert len(poses) == len(want) > 30, (len(poses), len(want))
for (t, m), w in zip(poses, want):
    assert t == w["log_time_ns"], (t, w["log_time_ns"])
    p, q = m.pose.pose.position, m.pose.pose.orientation
    wp, wq = w["message"]["pose"]["position"], w["message"]["pose"]["orientation"]
    assert (p.x, p.y, p.z) == (wp["x"], wp["y"], wp["z"]), (p, wp)
    assert (q.x, q.y, q.z, q.w) == (wq["x"], wq["y"], wq["z"], wq["w"]), (q, wq)
    cov = m.pose.covariance
    assert cov[0] > 0 and cov[7] > 0 and cov[35] > 0 and cov[1] == cov[6], cov
assert clouds > 0 and tfs == len(poses), (clouds, tfs)
print(f"rosbags_read: replay OK: {len(poses)} /amcl_pose equal to /pf/pose, {clouds} "
      f"/particle_cloud, {tfs} /tf")
PYEOF
echo "rosbags_read: 2 passed, 0 failed"
