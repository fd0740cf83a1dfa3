#!/usr/bin/env bash
# The one-face accuracy fixture's calibration on other seeds (README, sync: why the default
# sync.mode stays off): renders the fixture's sequence (tests/pipeline/CMakeLists.txt,
# synth_faces_one: 120 pairs, one face, sweep 0.4-2.5 m, simultaneous views, 0.15 ms stamp
# jitter) with seed 7 (the fixture's) and other seeds, and prints stereodist-error-terms for
# each under every sync.mode.
#
#   tools/seed_table.sh [BUILD_DIR] [WORK_DIR] [SEEDS...]
#
# BUILD_DIR defaults to build (needs stereodist-synth and stereodist-error-terms), WORK_DIR to a
# new temporary folder (about 12 s per rendering on the 2-core machine; an existing WORK_DIR is
# reused), SEEDS to 7 and 21-28.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
work=${2:-}
shift $(($# < 2 ? $# : 2))
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(7 21 22 23 24 25 26 27 28)
synth=$build/tools/synth/stereodist-synth
terms=$build/tools/bench/stereodist-error-terms
for b in "$synth" "$terms"; do
  [ -x "$b" ] || { echo "seed_table.sh: $b not built" >&2; exit 2; }
done
if [ -z "$work" ]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
fi
mkdir -p "$work"
sessions=()
for s in "${seeds[@]}"; do
  out=$work/one_face_seed$s
  [ -f "$out/index.csv" ] ||
    "$synth" faces --out "$out" --frames 120 --faces 1 --seed "$s" --force >/dev/null 2>&1
  sessions+=("$out")
done
for mode in off interpolate extrapolate; do
  echo "== sync.mode: $mode"
  "$terms" --sync "$mode" "${sessions[@]}"
done
