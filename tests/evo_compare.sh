#!/usr/bin/env bash
# Checks that `pf-replay diff` gives evo's numbers on the same data.
#
# Writes realistic trajectories (tests/examples/diff_fixtures.rs: 20 Hz ground truth, three
# noisy 10 Hz estimates at stamps that do not line up with it), exports them with
# `pf-replay export --format tum`, runs evo_ape / evo_rpe on the TUM files and
# `pf-replay diff --json` on the MCAP files, and compares every statistic:
#   - evo_ape -r trans_part  vs ape_translation_m      (no alignment, and with -a / --align)
#   - evo_ape -r angle_deg   vs ape_heading_deg
#   - evo_rpe -r trans_part --delta 1 --delta_unit m   vs rpe.translation_m
#   - evo_rpe -r angle_deg  --delta 1 --delta_unit m   vs rpe.rotation_deg
# with --t_max_diff equal to our --max-dt (0.01 = both defaults, and 0.02). Counts must be
# equal; rmse, mean, median, std, min, max agree to 1e-6 (sse to 1e-6 relative); our p95 is
# checked against numpy.percentile(evo's error array, 95).
#
# Needs python3 with evo: uses $EVO_PYTHON if set, else python3 if it imports evo, else
# installs evo from PyPI into a throwaway virtual environment. Exits 0 with a SKIP line when
# that is impossible, 1 when a number disagrees, 2 when the Rust side fails.
#
#   tests/evo_compare.sh            # from anywhere in the workspace
#   EVO_PYTHON=/tmp/evo-venv/bin/python tests/evo_compare.sh
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/evo_compare.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT
TOL="${EVO_COMPARE_TOL:-1e-6}"

skip() {
    echo "evo_compare: SKIP: $*"
    exit 0
}

# --- Python with evo -------------------------------------------------------------------
PY=""
for candidate in "${EVO_PYTHON:-}" python3; do
    if [ -n "$candidate" ] && command -v "$candidate" >/dev/null 2>&1 &&
        "$candidate" -c "import evo, numpy" >/dev/null 2>&1; then
        PY="$(command -v "$candidate")"
        break
    fi
done
if [ -z "$PY" ]; then
    command -v python3 >/dev/null 2>&1 || skip "python3 not found"
    echo "evo_compare: installing evo into a temporary virtual environment..."
    python3 -m venv "$WORK/venv" >/dev/null 2>&1 || skip "python3 -m venv failed"
    "$WORK/venv/bin/pip" install --quiet evo >"$WORK/pip.log" 2>&1 ||
        skip "pip install evo failed ($(tail -n 1 "$WORK/pip.log"))"
    PY="$WORK/venv/bin/python"
    "$PY" -c "import evo, numpy" >/dev/null 2>&1 || skip "evo does not import after install"
fi
EVO_VERSION="$("$PY" -c 'from importlib.metadata import version; print(version("evo"))' 2>/dev/null || echo '?')"
echo "evo_compare: evo $EVO_VERSION with $PY"

# evo keeps its settings under $HOME/.evo: give it a home of its own.
mkdir -p "$WORK/home"

# --- Rust side -------------------------------------------------------------------------
cd "$ROOT"
# Two builds: with `--example`, cargo would build only the example, not pf-replay's binary.
{ cargo build --quiet -p pf-replay --bin pf-replay &&
    cargo build --quiet -p pf-tests --example diff_fixtures; } ||
    { echo "evo_compare: cargo build failed" >&2; exit 2; }
TARGET="$(cargo metadata --format-version 1 --no-deps |
    "$PY" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
PF="$TARGET/debug/pf-replay"
"$TARGET/debug/examples/diff_fixtures" "$WORK" || { echo "evo_compare: fixtures failed" >&2; exit 2; }

export_tum() { # export_tum NAME TOPIC
    "$PF" export "$WORK/$1.mcap" --topic "$2" --format tum -o "$WORK/$1.tum" ||
        { echo "evo_compare: export of $1 failed" >&2; exit 2; }
}
export_tum ref /ground_truth
for run in run_a run_b run_c; do export_tum "$run" /pf/pose; done

# --- our side of every case: `pf-replay diff --json` ---------------------------------------
# CASES lists "NAME REF RUN MAX_DT ALIGN" lines for the evo side below.
CASES="$WORK/cases.txt"
: >"$CASES"
our_case() { # our_case REF REF_TOPIC RUN MAX_DT ALIGN(0|1)
    local ref="$1" ref_topic="$2" run="$3" max_dt="$4" align="$5"
    local name="${run}_vs_${ref}_dt${max_dt}_align${align}"
    local dir="$WORK/$name"
    mkdir -p "$dir"
    local ours=(--max-dt "$max_dt" --rpe-delta 1)
    [ "$align" = 1 ] && ours+=(--align)
    local status=0
    "$PF" diff "$WORK/$ref.mcap" "$WORK/$run.mcap" --ref-topic "$ref_topic" --topic /pf/pose \
        "${ours[@]}" --json >"$dir/ours.json" 2>"$dir/ours.err" || status=$?
    if [ "$status" -ne 0 ]; then
        echo "evo_compare: pf-replay diff failed on $name (exit $status):" >&2
        cat "$dir/ours.err" >&2
        exit 2
    fi
    echo "$name $ref $run $max_dt $align" >>"$CASES"
}

for run in run_a run_b run_c; do
    for max_dt in 0.01 0.02; do
        our_case ref /ground_truth "$run" "$max_dt" 0
    done
    our_case ref /ground_truth "$run" 0.02 1
done
# Run against run: nearly equal lengths and stamps, evo's lead/partner rules both ways.
our_case run_a /pf/pose run_b 0.01 0
our_case run_b /pf/pose run_a 0.02 1

# --- evo's side, and the comparison ------------------------------------------------------
# Each case runs evo_ape twice and evo_rpe twice with the command lines a user would type:
#   evo_ape tum REF.tum RUN.tum -r trans_part|angle_deg --t_max_diff DT --no_warnings [-a]
#   evo_rpe tum REF.tum RUN.tum -r trans_part|angle_deg --delta 1 --delta_unit m ...
# They run in one Python process through the console scripts' own code path (evo.cli's parser,
# then its `run(args)`, as `evo.cli.entry_points.launch` does): 44 runs as separate processes
# spent about 70 s importing numpy and matplotlib again each time.
FAILED=0
HOME="$WORK/home" MPLBACKEND=Agg "$PY" - "$WORK" "$CASES" "$TOL" <<'PYTHON' || FAILED=1
import contextlib, io, json, sys
from importlib import import_module
import numpy as np
from evo.tools import file_interface

work, cases, tol = sys.argv[1], sys.argv[2], float(sys.argv[3])
tools = {
    name: (import_module(f"evo.cli.{name}_parser").parser(), import_module(f"evo.cli.{name}"))
    for name in ("ape", "rpe")
}

def evo(tool, *argv):
    """`evo_<tool> ARGV...`: its parser and `run`, output captured (shown only on failure)."""
    parser, main = tools[tool]
    args = parser.parse_args([str(a) for a in argv])
    out = io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            main.run(args)
    except BaseException as e:
        sys.stderr.write(out.getvalue())
        raise RuntimeError(f"evo_{tool} {' '.join(map(str, argv))} failed: {e!r}") from e

failed = False
for line in open(cases):
    name, ref, run, max_dt, align = line.split()
    folder = f"{work}/{name}"
    r, e = f"{work}/{ref}.tum", f"{work}/{run}.tum"
    theirs_args = ["--t_max_diff", max_dt, "--no_warnings"] + (["-a"] if align == "1" else [])
    rpe_delta = ["--delta", "1", "--delta_unit", "m"]
    for zip_name, tool, relation, extra in [
        ("ape_trans", "ape", "trans_part", []),
        ("ape_angle", "ape", "angle_deg", []),
        ("rpe_trans", "rpe", "trans_part", rpe_delta),
        ("rpe_angle", "rpe", "angle_deg", rpe_delta),
    ]:
        evo(tool, "tum", r, e, "-r", relation, *extra, *theirs_args,
            "--save_results", f"{folder}/{zip_name}.zip")

    ours = json.load(open(f"{folder}/ours.json"))["runs"][0]
    pairs = [
        ("ape_translation_m", ours["ape_translation_m"], "ape_trans"),
        ("ape_heading_deg", ours["ape_heading_deg"], "ape_angle"),
        ("rpe.translation_m", (ours["rpe"] or {}).get("translation_m"), "rpe_trans"),
        ("rpe.rotation_deg", (ours["rpe"] or {}).get("rotation_deg"), "rpe_angle"),
    ]
    bad = []
    worst = 0.0
    lines = []
    for label, mine, zip_name in pairs:
        result = file_interface.load_res_file(f"{folder}/{zip_name}.zip")
        errors = result.np_arrays["error_array"]
        if mine is None:
            bad.append(f"{label}: we report no statistics, evo has {errors.size} values")
            continue
        theirs = dict(result.stats)
        theirs["p95"] = float(np.percentile(errors, 95))
        if mine["count"] != errors.size:
            bad.append(f"{label}: {mine['count']} values, evo {errors.size}")
        row = [f"{label:<18} n={errors.size:<5}"]
        for key in ["rmse", "mean", "median", "std", "min", "max", "sse", "p95"]:
            a, b = float(mine[key]), float(theirs[key])
            scale = max(1.0, abs(b)) if key == "sse" else 1.0
            d = abs(a - b) / scale
            worst = max(worst, d)
            if not d <= tol:
                bad.append(f"{label}.{key}: ours {a!r}, evo {b!r} (|diff| {abs(a - b):.3e})")
            row.append(f"{key} {b:.6f}")
        lines.append("  ".join(row))
    matched = ours["association"]
    print(f"{name}: matched {matched['matched']} (ref unmatched {matched['ref_unmatched']}, "
          f"run unmatched {matched['run_unmatched']}, repeated {matched['repeated_partners']}); "
          f"largest difference {worst:.2e}")
    for line in lines:
        print("    evo  " + line)
    for b in bad:
        print("    DISAGREE " + b)
    failed = failed or bool(bad)
sys.exit(1 if failed else 0)
PYTHON

if [ "$FAILED" -ne 0 ]; then
    echo "evo_compare: FAIL: pf-replay diff and evo $EVO_VERSION disagree (tolerance $TOL)"
    exit 1
fi
echo "evo_compare: OK: pf-replay diff agrees with evo $EVO_VERSION to $TOL on every statistic"
