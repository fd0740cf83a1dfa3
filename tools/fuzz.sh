#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz, clang, -fsanitize=fuzzer,address,undefined) into
# build-fuzz and runs each for SECONDS (default 60), one at a time, starting from its seed
# corpus tests/fuzz/corpus/<target>. New inputs go to build-fuzz/corpus/<target>, findings to
# build-fuzz/findings/<target>/ (crash-*, leak-*, oom-*, timeout-*); a fixed finding is copied
# into tests/fuzz/corpus/<target>/ so that CI (ctest fuzz_replay_<target>) replays it.
#
#   tools/fuzz.sh [SECONDS]
#   FUZZ_TARGETS="index pfm" tools/fuzz.sh 600      # some targets only
#   STEREODIST_BUILD_DIR=build-mine tools/fuzz.sh    # another build folder
# Prints one line per target: executions, final coverage, corpus size, findings. Exit 1 when
# a target found anything.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
build=${STEREODIST_BUILD_DIR:-build-fuzz}
targets=(${FUZZ_TARGETS:-index manifest calibration config frame_decoder ply pfm})
CLANG=${STEREODIST_CLANG:-clang++-14}
command -v "$CLANG" > /dev/null ||
  { echo "tools/fuzz.sh: $CLANG not found (apt-get install clang-14 libfuzzer-14-dev)" >&2; exit 2; }

LAUNCHER=()
if command -v ccache > /dev/null; then
  export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
  LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${LAUNCHER[@]}" \
  -DCMAKE_CXX_COMPILER="$CLANG" -DSTEREODIST_FUZZ=ON -DSTEREODIST_SANITIZE=address,undefined \
  > /dev/null
cmake --build "$build" -j"$(nproc 2>/dev/null || echo 2)" \
  --target "${targets[@]/#/fuzz_}"

# Leaks are findings too; a malloc above 2 GB (a size read from the input) is reported as
# out-of-memory by libFuzzer itself (-malloc_limit_mb).
export ASAN_OPTIONS="detect_leaks=1:allocator_may_return_null=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
status=0
printf '%-14s %12s %8s %8s %s\n' target executions coverage corpus findings
for t in "${targets[@]}"; do
  corpus="$build/corpus/$t"
  findings="$build/findings/$t"
  mkdir -p "$corpus" "$findings"
  log="$build/findings/$t.log"
  rc=0
  # One child process (-fork=1) that is restarted after a finding, so that one finding does
  # not end the run: every crash, timeout and out-of-memory input is kept.
  "$build/tests/fuzz/fuzz_$t" -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
    -artifact_prefix="$findings/" "$corpus" "tests/fuzz/corpus/$t" > "$log" 2>&1 || rc=$?
  # The parent's status lines: "#EXECUTIONS: cov: N ft: N corp: N exec/s N ...".
  execs=$(sed -n 's/^#\([0-9]*\): cov:.*/\1/p' "$log" | tail -1)
  cov=$(sed -n 's/^#[0-9]*: cov: \([0-9]*\).*/\1/p' "$log" | tail -1)
  found=$(find "$findings" -maxdepth 1 -type f | wc -l)
  printf '%-14s %12s %8s %8s %s\n' "$t" "${execs:-?}" "${cov:-?}" \
    "$(find "$corpus" -type f | wc -l)" "$found"
  if [ "$rc" -ne 0 ] || [ "$found" -ne 0 ]; then
    status=1
    echo "tools/fuzz.sh: $t: exit $rc, see $log and $findings/" >&2
    grep -m3 -E 'ERROR|SUMMARY|fuzz check failed' "$log" >&2 || true
  fi
done
# Scratch folders of fuzzing processes that crashed (no atexit): those whose process is gone.
for d in /dev/shm/stereodist_fuzz_*; do
  [ -d "$d" ] && ! kill -0 "${d##*_}" 2> /dev/null && rm -rf "$d"
done
exit $status
