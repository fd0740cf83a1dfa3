#!/usr/bin/env bash
# Sets up, builds and runs every test (ctest). The real-driver tests (label vivid) boot
# Debian's kernel under qemu; they skip, with the reason, where qemu cannot run.
# Usage: tools/test.sh [ctest args...], e.g. tools/test.sh -L unit
set -euo pipefail
cd "$(dirname "$0")/.."
STEREODIST_TEST_PACKAGES=1 tools/bootstrap.sh
JOBS=$(nproc 2>/dev/null || echo 2)
start=$(date +%s)
ctest --test-dir build --output-on-failure -j"$JOBS" "$@"
echo "tools/test.sh: tests took $(( $(date +%s) - start )) s" >&2
