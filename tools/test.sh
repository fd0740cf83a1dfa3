#!/usr/bin/env bash
# Sets up, builds and runs every test (ctest). The real-driver tests (label vivid) boot
# Debian's kernel under qemu; they skip, with the reason, where qemu cannot run.
# Usage: tools/test.sh [ctest args...], e.g. tools/test.sh -L unit
#
#   tools/test.sh --sanitize address,undefined [ctest args...]
#       builds into build-asan (ASan + UBSan, UB is fatal) and runs every unit and CLI test;
#   tools/test.sh --sanitize thread [ctest args...]
#       builds into build-tsan and runs the capture, pipeline and runner tests (vivid included
#       where qemu runs).
# Only the targets those tests need are built; STEREODIST_BUILD_DIR overrides the folder.
# Every sanitizer report, also from a stereodist process a CLI test started, is written to
# BUILD/sanitizer/ and fails the run. Suppressions (with the reason for each): tests/sanitizers/.
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=$(nproc 2>/dev/null || echo 2)

sanitize=""
case "${1:-}" in
  --sanitize) sanitize=${2:?usage: tools/test.sh --sanitize address,undefined|thread}; shift 2 ;;
  --sanitize=*) sanitize=${1#--sanitize=}; shift ;;
esac

if [ -z "$sanitize" ]; then
  STEREODIST_TEST_PACKAGES=1 tools/bootstrap.sh
  start=$(date +%s)
  ctest --test-dir "${STEREODIST_BUILD_DIR:-build}" --output-on-failure -j"$JOBS" "$@"
  echo "tools/test.sh: tests took $(( $(date +%s) - start )) s" >&2
  exit 0
fi

# The capture, pipeline and runner test programs TSan runs (every test in them).
TSAN_PROGRAMS=(replay_source_test pairer_test live_source_test pipeline_test run_cli_test)
# And the vivid batch (the real driver under qemu) with the tests that start, stop, reopen and
# read the capture threads' statistics from other threads. Under TSan in software emulation
# the capture runs several times slower than vivid's 25 fps, so the tests' pair-rate
# assertions cannot hold: this run takes the races (any report fails it), the normal run
# (tools/test.sh) asserts their results; the Vivid.* verdicts are not selected here.
TSAN_VIVID_FILTER='Vivid.StreamsBothCameras*:Vivid.LiveStatsCanBeReadFromAnyThread*:Vivid.DisconnectedCamera*:Vivid.BothCamerasRemoved*:Vivid.FatalStreamingError*'

case "$sanitize" in
  address,undefined | undefined,address | address | undefined)
    build=${STEREODIST_BUILD_DIR:-build-asan}
    # Every test program (the build's default target) and the stereodist binary the CLI tests
    # fork (STEREODIST_BINARY_DIR points them at this build's one).
    targets=(all)
    ;;
  thread)
    build=${STEREODIST_BUILD_DIR:-build-tsan}
    # stereodist-synth renders the sequences the run CLI and vivid tests need (fixtures).
    targets=("${TSAN_PROGRAMS[@]}" vivid_test stereodist stereodist-synth)
    export STEREODIST_VIVID_FILTER="$TSAN_VIVID_FILTER" STEREODIST_VIVID_TIMEOUT=600
    ;;
  *) echo "tools/test.sh: --sanitize takes address,undefined or thread, not '$sanitize'" >&2
     exit 2 ;;
esac

LAUNCHER=()
if command -v ccache > /dev/null; then
  export CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
  LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
fi
start=$(date +%s)
# The tests' fixture sequences are rendered by the normal build's generator when there is one
# (tools/test.sh builds it; brought up to date here): under ASan rendering them takes many
# minutes. The generator's own tests still run under the sanitizer.
fixture_synth=()
if [ -f build/build.ninja ] && cmake --build build --target stereodist-synth > /dev/null; then
  fixture_synth=(-DSTEREODIST_FIXTURE_SYNTH="$PWD/build/tools/synth/stereodist-synth")
fi
# -O1 -g1: the optimisation the sanitizers' docs recommend and line tables for the reports'
# stacks (full debug info and -O2 double the build time for nothing the reports use); asserts
# stay on.
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "${LAUNCHER[@]}" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DSTEREODIST_SANITIZE="$sanitize" \
  "${fixture_synth[@]}" > /dev/null
cmake --build "$build" -j"$JOBS" --target "${targets[@]}"
built=$(date +%s)
echo "tools/test.sh: --sanitize $sanitize build took $(( built - start )) s" >&2

logs="$PWD/$build/sanitizer"
rm -rf "$logs" && mkdir -p "$logs"
supp="$PWD/tests/sanitizers"
# exitcode 86: a report is never mistaken for the exit code 1 or 2 a CLI test expects.
common="exitcode=86:log_path=$logs/report:print_summary=1"
# intercept_tls_get_addr=0: gcc 12's LeakSanitizer takes some dynamic TLS blocks of glibc >= 2.25
# for a glibc 2.19 header, by their address, and its check at exit then crashes scanning them
# ("Tracer caught signal 11", google/sanitizers#1322): `calibrate` did so in 1 of 2 runs once the
# program no longer loaded GDAL (a different memory layout). Static TLS is still scanned.
export ASAN_OPTIONS="$common:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1:intercept_tls_get_addr=0"
export LSAN_OPTIONS="$common:suppressions=$supp/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="$common:print_stacktrace=1:halt_on_error=1"
export TSAN_OPTIONS="$common:halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp"
# Tests that bound a duration (a run ends within half a second of SIGINT) scale it by this:
# an instrumented build on a busy machine is several times slower.
export STEREODIST_SANITIZER_TIME_SCALE=4

selection=()
if [ "$sanitize" = thread ]; then
  # ctest selects by test name; take the names of every test of the TSan programs (fixture
  # set-up tests they need are added by ctest itself).
  regex=$(ctest --test-dir "$build" --show-only=json-v1 | jq -r --arg progs \
    "$(printf '%s\n' "${TSAN_PROGRAMS[@]}")" '
      ($progs | split("\n")) as $p
      | [.tests[] | select((.command // [])
          | any(.[]; (split("/") | last) as $b | ($p | index($b)) != null)
            or any(.[]; test("run_vivid_tests.sh$")))
        | .name | gsub("(?<c>[][.*+?()|^$\\\\{}])"; "\\\(.c)")]
      | "^(" + join("|") + ")$"')
  selection=(-R "$regex")
else
  selection=(-L '^(unit|cli)$')
fi

rc=0
ctest --test-dir "$build" --output-on-failure -j"$JOBS" "${selection[@]}" "$@" || rc=$?

# The vivid batch runs in the VM: run_vivid_tests.sh gives it these options, its reports land
# in the batch's results folder (and anything else a sanitizer printed in the guest's log).
guest_results="$build/vivid/results"
for f in "$guest_results"/sanitizer-report.*; do
  [ -f "$f" ] && cp "$f" "$logs/vivid_guest.${f##*/}"
done
guest_log="$guest_results/guest_output.log"
if [ -f "$guest_log" ] && grep -q "Sanitizer" "$guest_log"; then
  cp "$guest_log" "$logs/report.vivid_guest_output"
fi
reports=$(find "$logs" -type f | sort)
if [ -n "$reports" ]; then
  echo "tools/test.sh: sanitizer reports (--sanitize $sanitize):" >&2
  for f in $reports; do
    echo "---- $f" >&2
    cat "$f" >&2
  done
  rc=1
fi
echo "tools/test.sh: --sanitize $sanitize tests took $(( $(date +%s) - built )) s" >&2
exit $rc
