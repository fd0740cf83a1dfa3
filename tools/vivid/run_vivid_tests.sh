#!/bin/bash
# Runs the vivid real-driver tests: boots the VM once (tools/vivid/vivid_vm.sh) and runs
# BUILD/tests/capture/vivid_test inside it against vivid's devices. The results land in
# BUILD/vivid/results (vivid_test.json, guest_output.log, console.log, vivid_bench.json), where
# the host side of each vivid test (ctest label vivid) reads its verdict.
#
#   run_vivid_tests.sh BUILD_DIR [extra gtest args...]
#   STEREODIST_VIVID_FILTER=PATTERN   only these tests (gtest filter; tools/test.sh --sanitize
#                                     thread uses it), STEREODIST_VIVID_TIMEOUT=S the VM's limit
#
# Exit status: 0 when the batch ran (each test reports its own result), 77 when the VM cannot
# run here (reason in BUILD/vivid/results/skip_reason), 1 when the batch itself failed.
set -u -o pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
build=${1:?usage: run_vivid_tests.sh BUILD_DIR}
shift
build=$(cd "$build" && pwd)
results="$build/vivid/results"
rm -rf "$results" && mkdir -p "$results"
test_bin="$build/tests/capture/vivid_test"
for bin in "$test_bin" "$build/src/app/stereodist"; do
  [ -x "$bin" ] || { echo "run_vivid_tests: $bin is not built" >&2; exit 1; }
done

# The HDMI loopback test plays a synthetic stereo pair with a face at a known distance into
# vivid's output nodes; render it here, natively (the guest would take much longer).
synth="$build/tools/synth/stereodist-synth"
if [ -x "$synth" ]; then
  "$synth" faces --out "$results/loopback_session" --frames 1 --min-depth-m 1.0 \
    --max-depth-m 1.01 --png > "$results/synth.log" 2>&1 ||
    echo "run_vivid_tests: stereodist-synth failed; see $results/synth.log" >&2
fi

# vivid instances: 0 and 1 are webcams (/dev/video0, /dev/video1); 2 and 3 are HDMI loopbacks
# (capture /dev/video2 + output /dev/video3, capture /dev/video4 + output /dev/video5).
params="n_devs=4 node_types=0x1,0x1,0x101,0x101 num_inputs=1,1,1,1 input_types=0x0,0x0,0x3,0x3"
params+=" num_outputs=1,1,1,1 output_types=0x0,0x0,0x1,0x1"

# The guest starts with a clean environment: a sanitizer run's options (tools/test.sh
# --sanitize) go with the command, its reports into the results folder (the only one the guest
# can write), as RESULTS/sanitizer-report.PID.
guest_env=()
for v in ASAN_OPTIONS LSAN_OPTIONS UBSAN_OPTIONS TSAN_OPTIONS; do
  [ -n "${!v:-}" ] || continue
  guest_env+=("$v=$(sed -E "s#(^|:)log_path=[^:]*#\1log_path=$results/sanitizer-report#" <<< "${!v}")")
done

"$here/vivid_vm.sh" --cache "$build/vivid/cache" --results "$results" --vivid "$params" \
  --timeout "${STEREODIST_VIVID_TIMEOUT:-300}" -- \
  env "${guest_env[@]}" "$test_bin" --gtest_output="json:$results/vivid_test.json" \
  ${STEREODIST_VIVID_FILTER:+--gtest_filter="$STEREODIST_VIVID_FILTER"} "$@"
rc=$?
[ $rc -eq 77 ] && exit 77
if [ ! -s "$results/vivid_test.json" ]; then
  echo "run_vivid_tests: the VM batch wrote no results (exit $rc); last console lines:" >&2
  tail -n 20 "$results/console.log" >&2 2> /dev/null
  tail -n 40 "$results/guest_output.log" >&2 2> /dev/null
  exit 1
fi
grep -a -E '^\[  (PASSED|FAILED|SKIPPED) +\]|^\[==========\] [0-9]+ tests' "$results/guest_output.log" >&2
exit 0
