#!/usr/bin/env bash
# Regenerates the bundled demo sequence config/demo (a rendered webcam pair, f = 600 px,
# B = 60 mm, 640x480 MJPEG, one face moving over 0.4-2.5 m and back) with stereodist-synth.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x build/tools/synth/stereodist-synth ] || tools/bootstrap.sh
build/tools/synth/stereodist-synth faces --out config/demo --frames 90 --seed 7 \
  --jpeg-quality 80 "$@"
