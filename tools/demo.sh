#!/usr/bin/env bash
# Sets up and builds stereodist, then runs the daemon on the bundled demo sequence
# (config/demo: a rendered webcam pair watching a face move from 0.4 to 2.5 m), printing the
# measured distance per frame beside the true one.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/bootstrap.sh
echo "== stereodist run --replay config/demo --pace realtime" >&2
exec build/src/app/stereodist run --replay config/demo --pace "${PACE:-realtime}" "$@"
