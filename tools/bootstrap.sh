#!/usr/bin/env bash
# Installs what stereodist needs from Debian 12's archive (idempotent, non-interactive) and
# configures and builds it in build/. Usage: tools/bootstrap.sh [extra cmake args...]
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build pkg-config git
  libopencv-dev opencv-data libopencv-contrib-dev
  libv4l-dev v4l-utils
  libeigen3-dev libgtest-dev libgmock-dev
  libcli11-dev libspdlog-dev nlohmann-json3-dev libyaml-cpp-dev
  # The real-driver tests: Debian's own kernel with vivid, booted under qemu.
  qemu-system-x86 busybox-static cpio kmod xz-utils
)

missing=()
for p in "${PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "bootstrap: installing ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

JOBS=$(nproc 2>/dev/null || echo 2)
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "$@" >/dev/null
cmake --build build -j"$JOBS"
