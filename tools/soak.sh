#!/usr/bin/env bash
# Soak test: runs `stereodist run --replay config/demo --loop --pace fast --format jsonl` for
# MINUTES and samples its resident memory, open file descriptors, threads, CPU time and output
# every 10 s. Then stops it with SIGINT and prints the growth: RSS after the first minute of
# work (60 s of CPU time: warm-up, caches, detector, thread stacks) against the end and the
# peak, and the fd count.
#
#   tools/soak.sh MINUTES [-- extra run args...]
#   STEREODIST_BUILD_DIR=build-x tools/soak.sh 30     # binary of another build (default build)
#   SOAK_INTERVAL_S=10 SOAK_OUT=DIR                    # sampling period, where results go
#
# Results in SOAK_OUT (default BUILD/soak): samples.csv, stderr.log, summary.txt. Exit 0 when
# RSS grew less than 1 MiB after the first minute, no fd was leaked and the run ended
# cleanly; 1 otherwise; 2 for bad arguments.
#
#   tools/soak.sh MINUTES --vivid [-- extra run args...]
#       the same sampling of `stereodist run --left /dev/video0 --right /dev/video1` on the
#       real V4L2 stack (vivid under qemu, tools/vivid/vivid_vm.sh), both cameras unplugged
#       (the vivid platform device unbound) and replugged 3 s later every minute. Results in
#       BUILD/soak-vivid (summary.txt also counts the unplugs and the recoveries the run logged);
#       exit 77 where qemu cannot run. The VM's clock and CPU are emulated (TCG): RSS and fd
#       growth are what it measures, not speed.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-}
if ! [[ "$minutes" =~ ^[0-9]+$ ]] || [ "$minutes" -lt 2 ]; then
  echo "usage: tools/soak.sh MINUTES (at least 2) [-- extra run args...]" >&2
  exit 2
fi
shift
mode=replay
case "${1:-}" in
  --vivid) mode=vivid; shift ;;
  # Inside the VM (the environment is cleared there): --vivid-guest BUILD OUT.
  --vivid-guest) mode=guest; STEREODIST_BUILD_DIR=$2; SOAK_OUT=$3; shift 3 ;;
esac
[ "${1:-}" = "--" ] && shift
build=${STEREODIST_BUILD_DIR:-build}
bin="$build/src/app/stereodist"
[ -x "$bin" ] || { echo "tools/soak.sh: $bin is not built (tools/bootstrap.sh)" >&2; exit 2; }
interval=${SOAK_INTERVAL_S:-10}

if [ "$mode" = vivid ]; then
  out=$(mkdir -p "${SOAK_OUT:-$build/soak-vivid}" && cd "${SOAK_OUT:-$build/soak-vivid}" && pwd)
  build_abs=$(cd "$build" && pwd)
  find "$out" -mindepth 1 -delete
  # Two vivid webcams (/dev/video0, /dev/video1), 640x480 like the demo calibration.
  rc=0
  tools/vivid/vivid_vm.sh --cache "$build/vivid/cache" --results "$out" \
    --vivid "n_devs=2 node_types=0x1,0x1 num_inputs=1,1 input_types=0x0,0x0" \
    --timeout $(( minutes * 60 + 300 )) -- \
    "$PWD/tools/soak.sh" "$minutes" --vivid-guest "$build_abs" "$out" "$@" || rc=$?
  [ -f "$out/guest_output.log" ] && cat "$out/guest_output.log" >&2
  [ $rc -eq 77 ] && { echo "tools/soak.sh: skipped: $(cat "$out/skip_reason")" >&2; exit 77; }
  exit $rc
fi
out=${SOAK_OUT:-$build/soak}
mkdir -p "$out"
samples="$out/samples.csv"
hz=$(getconf CLK_TCK)
page_kb=$(( $(getconf PAGESIZE) / 1024 ))

# Output lines (one per frame pair; the {"event": ...} status lines are not counted) are
# counted, not kept (the pace is as fast as the machine goes).
lines_file="$out/output_lines"
rm -f "$lines_file"
if [ "$mode" = guest ]; then
  source_args=(--left /dev/video0 --right /dev/video1 --calib config/demo/calibration.yaml)
else
  source_args=(--replay config/demo --loop --pace fast)
fi
("$bin" run "${source_args[@]}" --format jsonl "$@" 2> "$out/stderr.log" |
   grep -vc '^{"event"' > "$lines_file") &
pipeline=$!
pid=""
for _ in $(seq 50); do
  pid=$(pgrep -P "$pipeline" -x stereodist || true)
  [ -n "$pid" ] && break
  # The subshell may exec the pipeline's first command itself.
  if [ "$(cat /proc/$pipeline/comm 2> /dev/null)" = stereodist ]; then pid=$pipeline; break; fi
  sleep 0.1
done
[ -n "$pid" ] || { echo "tools/soak.sh: stereodist did not start; see $out/stderr.log" >&2; exit 1; }

# RSS split (kernel 4.5+): anonymous memory (the heap, the frame pool) and file-backed pages
# (shared libraries' code as it is first run, mapped driver buffers), to tell a leak from pages
# of code that a rare path (a reopen) touches for the first time.
echo "elapsed_s,rss_kb,fds,threads,cpu_s,written_bytes,rss_anon_kb,rss_file_kb" > "$samples"
start=$(date +%s)
end=$(( start + minutes * 60 ))
sample() {
  local now rss fds thr cpu wchar anon file
  now=$(( $(date +%s) - start ))
  [ -r "/proc/$pid/statm" ] || return 1
  rss=$(( $(awk '{print $2}' "/proc/$pid/statm") * page_kb ))
  fds=$(find "/proc/$pid/fd" -mindepth 1 -maxdepth 1 2> /dev/null | wc -l)
  thr=$(awk '/^Threads:/{print $2}' "/proc/$pid/status")
  # utime and stime are fields 14 and 15; the command name (field 2) has no spaces here.
  cpu=$(awk -v hz="$hz" '{printf "%.1f", ($14 + $15) / hz}' "/proc/$pid/stat")
  wchar=$(awk '/^wchar:/{print $2}' "/proc/$pid/io" 2> /dev/null || echo 0)
  anon=$(awk '/^RssAnon:/{print $2}' "/proc/$pid/status")
  file=$(awk '/^RssFile:/{print $2}' "/proc/$pid/status")
  echo "$now,$rss,$fds,$thr,$cpu,$wchar,${anon:-0},${file:-0}" >> "$samples"
}
unplugger=""
unplugs_file="$out/unplugs"
echo 0 > "$unplugs_file"
# Each unplug's unbind and bind times (s since the start): the summary takes neither its
# reference nor its fd counts while a camera is away or reopening.
unplug_times="$out/unplug_times.csv"
: > "$unplug_times"
if [ "$mode" = guest ]; then
  # Every minute both cameras go away (the platform device unbound: every node removed) and
  # come back 3 s later as new devices, as a replugged USB hub would.
  drv=/sys/bus/platform/drivers/vivid
  (
    n=0
    # None in the last 30 s: the last sample is taken with both cameras streaming (during a
    # reopen the old and the new driver buffers are both mapped for a moment).
    while sleep 57 && [ $(( $(date +%s) + 30 )) -lt "$end" ]; do
      gone=$(( $(date +%s) - start ))
      echo vivid.0 > "$drv/unbind" 2> /dev/null || continue
      sleep 3
      echo vivid.0 > "$drv/bind"
      echo "$gone,$(( $(date +%s) - start ))" >> "$unplug_times"
      n=$((n + 1))
      echo "$n" > "$unplugs_file"
    done
  ) &
  unplugger=$!
fi
alive=1
smaps_taken=0
while [ "$(date +%s)" -lt "$end" ]; do
  sample || { alive=0; break; }
  # Where the memory is, by mapping, once after the first minute and at the end: a growth
  # shows in which mapping it is (heap, frame pool, a library's pages, driver buffers).
  if [ $smaps_taken = 0 ] && [ $(( $(date +%s) - start )) -ge 90 ]; then
    cp "/proc/$pid/smaps" "$out/smaps_90s.txt" 2> /dev/null || true
    smaps_taken=1
  fi
  sleep "$interval"
done
cp "/proc/$pid/smaps" "$out/smaps_end.txt" 2> /dev/null || true
[ $alive = 1 ] && sample || alive=0
if [ -n "$unplugger" ]; then
  kill "$unplugger" 2> /dev/null || true
  wait "$unplugger" 2> /dev/null || true
  # The last unplug may have been cut short: leave the cameras plugged in.
  [ -e /dev/video0 ] || echo vivid.0 > /sys/bus/platform/drivers/vivid/bind 2> /dev/null || true
fi

rc=0
if [ $alive = 1 ]; then
  kill -INT "$pid"
  for _ in $(seq 100); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
  if kill -0 "$pid" 2> /dev/null; then
    echo "tools/soak.sh: stereodist did not stop 10 s after SIGINT" >&2
    kill -KILL "$pid"
    rc=1
  fi
fi
wait "$pipeline" 2> /dev/null || true
run_status=$(sed -n '$p' "$out/stderr.log" 2> /dev/null || true)

summary=$(awk -F, -v minutes="$minutes" -v alive="$alive" -v ut="$unplug_times" '
  FILENAME == ut { gone[++u] = $1; back[u] = $2; next }  # unplug_times.csv (may be empty)
  FNR == 1 { next }
  { i = FNR; t[i] = $1; rss[i] = $2; fd[i] = $3; thr[i] = $4; cpu[i] = $5; an[i] = $7; fi[i] = $8
    n = i
    # Settled: not while a camera is away or within 15 s of its coming back (its reopen).
    settled[i] = 1
    for (k = 1; k <= u; ++k) if (t[i] >= gone[k] - 1 && t[i] <= back[k] + 15) settled[i] = 0 }
  END {
    # The reference: the end of the first minute of work, i.e. the first settled sample after
    # 60 s of CPU time (on a busy machine wall time says little), else the first at or after
    # 60 s.
    for (i = 2; i <= n; ++i) if (cpu[i] >= 60 && settled[i]) { ref = i; break }
    if (!ref) for (i = 2; i <= n; ++i) if (t[i] >= 60) { ref = i; break }
    peak = 0; fdmin = 1e9; fdmax = 0
    for (i = ref; i <= n; ++i) {
      if (rss[i] > peak) peak = rss[i]
      if (fd[i] < fdmin) fdmin = fd[i]
      if (fd[i] > fdmax) fdmax = fd[i]
    }
    printf "duration_s %d\nsamples %d\nreference_sample_s %d\nrss_start_kb %d\nrss_1min_kb %d\nrss_end_kb %d\n", \
      t[n], n - 1, t[ref], rss[2], rss[ref], rss[n]
    printf "rss_peak_after_1min_kb %d\nrss_growth_after_1min_kb %d\nrss_peak_growth_after_1min_kb %d\n", \
      peak, rss[n] - rss[ref], peak - rss[ref]
    printf "rss_anon_growth_after_1min_kb %d\nrss_file_growth_after_1min_kb %d\n", \
      an[n] - an[ref], fi[n] - fi[ref]
    # A frame file being read can be open at a sample: compare the lowest count of three
    # settled samples at one minute with the lowest of the last three.
    a = 1e9; b = 1e9; m = 0
    for (i = ref; i <= n && m < 3; ++i) if (settled[i]) { if (fd[i] < a) a = fd[i]; ++m }
    m = 0
    for (i = n; i >= ref && m < 3; --i) if (settled[i]) { if (fd[i] < b) b = fd[i]; ++m }
    printf "fds_start %d\nfds_min_after_1min %d\nfds_max_after_1min %d\nfds_end %d\n", \
      fd[2], fdmin, fdmax, fd[n]
    printf "fds_base_1min %d\nfds_base_end %d\n", a, b
    printf "threads_end %d\ncpu_s %.1f\nalive_at_end %d\n", thr[n], cpu[n], alive
  }' "$unplug_times" "$samples")
{
  echo "$summary"
  echo "output_lines $(cat "$lines_file" 2> /dev/null || echo 0)"
  if [ "$mode" = guest ]; then
    echo "unplugs $(cat "$unplugs_file")"
    echo "measurement_paused_logged $(grep -c 'measurement paused' "$out/stderr.log" || true)"
    echo "streaming_again_logged $(grep -c 'streaming again' "$out/stderr.log" || true)"
  fi
  echo "last_stderr_line $run_status"
} | tee "$out/summary.txt"

growth=$(awk '/^rss_growth_after_1min_kb/{print $2}' <<< "$summary")
fd1=$(awk '/^fds_base_1min/{print $2}' <<< "$summary")
fd2=$(awk '/^fds_base_end/{print $2}' <<< "$summary")
if [ "$alive" != 1 ]; then
  echo "tools/soak.sh: FAIL: stereodist ended before the soak did; see $out/stderr.log" >&2
  rc=1
fi
if [ "$growth" -ge 1024 ]; then
  echo "tools/soak.sh: FAIL: RSS grew $growth kB after the first minute" >&2
  rc=1
fi
if [ "$fd2" -gt "$fd1" ]; then
  echo "tools/soak.sh: FAIL: open fds grew from $fd1 (1 min) to $fd2 (end)" >&2
  rc=1
fi
if [ "$mode" = guest ]; then
  # Each unplug takes both cameras away: each of them must say it streams again (the last
  # unplug may fall after the end).
  unplugs=$(cat "$unplugs_file")
  again=$(grep -c 'streaming again' "$out/stderr.log" || true)
  if [ "$again" -lt $(( 2 * (unplugs - 1) )) ]; then
    echo "tools/soak.sh: FAIL: $unplugs unplugs but only $again recoveries logged" >&2
    rc=1
  fi
fi
[ $rc = 0 ] && echo "tools/soak.sh: PASS ($minutes min)" >&2
exit $rc
