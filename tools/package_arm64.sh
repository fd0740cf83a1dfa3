# tools/package.sh --arch arm64 (sourced by it: uses ROOT, JOBS and log).
#
# The arm64 libraries are not installed on this machine: Debian's libopencv-*-dev are not
# co-installable across architectures (apt would remove the amd64 ones). Instead the arm64
# packages the project links, with their dependencies as apt resolves them for a bare arm64
# system, are downloaded from the archive apt already uses and unpacked into a sysroot that
# crossbuild-essential-arm64's g++ compiles against and qemu-user runs from.
#
# Environment: STEREODIST_ARM64_DIR (default build-arm64: debs/, sysroot/, build/ and the
# .deb), STEREODIST_ARM64_TESTS (test programs to build, default every unit test program),
# STEREODIST_ARM64_CTEST (ctest arguments, default -L unit), STEREODIST_HOST_BUILD (the x86-64
# build whose stereodist-synth renders the test fixtures and whose stereodist the demo JSONL is
# compared against, default build).

ARM64_DIR=${STEREODIST_ARM64_DIR:-$ROOT/build-arm64}
ARM64_SYSROOT=$ARM64_DIR/sysroot
ARM64_BUILD=$ARM64_DIR/build
ARM64_TRIPLET=aarch64-linux-gnu
HOST_BUILD=${STEREODIST_HOST_BUILD:-$ROOT/build}
# The -dev packages of tools/bootstrap.sh that the build links or includes, for arm64.
ARM64_DEV_PACKAGES=(
  libc6-dev libstdc++-12-dev
  libopencv-dev libopencv-contrib-dev libv4l-dev libeigen3-dev libgtest-dev libgmock-dev
  libcli11-dev libspdlog-dev libfmt-dev nlohmann-json3-dev libyaml-cpp-dev
  libjpeg62-turbo-dev libpng-dev libsystemd-dev libmosquitto-dev libcpp-httplib-dev
)

# crossbuild-essential-arm64, qemu-user-static and arm64 as a dpkg architecture (for apt's
# package lists; nothing arm64 is installed on this machine).
arm64_host_tools() {
  local missing=() p
  for p in crossbuild-essential-arm64 qemu-user-static; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  local foreign=1
  dpkg --print-foreign-architectures | grep -qx arm64 || foreign=0
  [ ${#missing[@]} = 0 ] && [ "$foreign" = 1 ] && return 0
  if [ "$(id -u)" != 0 ]; then
    log "--arch arm64 needs root once: dpkg --add-architecture arm64 and apt-get install" \
        "crossbuild-essential-arm64 qemu-user-static"
    exit 2
  fi
  [ "$foreign" = 1 ] || dpkg --add-architecture arm64
  apt-get update -qq
  if [ ${#missing[@]} != 0 ]; then
    log "installing ${missing[*]}"
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

# Unpacks the arm64 packages into ARM64_SYSROOT (again only when apt resolves other versions).
arm64_sysroot() {
  local debs=$ARM64_DIR/debs list=$ARM64_DIR/packages.txt status=$ARM64_DIR/empty-status
  mkdir -p "$debs"
  : >"$status"
  # An empty dpkg status and arm64 as the native architecture: apt resolves the closure a
  # bare arm64 Debian 12 would install.
  apt-get -s -o Dir::State::status="$status" -o APT::Architecture=arm64 \
    -o APT::Architectures::=arm64 -o Debug::NoLocking=1 install --no-install-recommends \
    "${ARM64_DEV_PACKAGES[@]}" >"$ARM64_DIR/resolve.log" 2>&1 ||
    { tail -20 "$ARM64_DIR/resolve.log" >&2; log "apt cannot resolve the arm64 packages"; exit 1; }
  # "Inst NAME (VERSION ARCHIVE [ARCH]) ..." -> NAME:ARCH=VERSION
  sed -n 's/^Inst \([^ ]*\) (\([^ ]*\) [^[]*\[\([a-z0-9]*\)\].*/\1:\3=\2/p' \
    "$ARM64_DIR/resolve.log" | sort >"$list.new"
  if [ -f "$ARM64_SYSROOT/.packages" ] && cmp -s "$list.new" "$ARM64_SYSROOT/.packages"; then
    rm -f "$list.new"
    return 0
  fi
  mv "$list.new" "$list"
  local want=() spec name arch version
  while IFS= read -r spec; do
    name=${spec%%:*}; arch=${spec#*:}; arch=${arch%%=*}; version=${spec#*=}
    [ -f "$debs/${name}_${version//:/%3a}_${arch}.deb" ] || want+=("$spec")
  done <"$list"
  if [ ${#want[@]} != 0 ]; then
    log "downloading ${#want[@]} arm64 packages into $debs"
    (cd "$debs" && apt-get download -o APT::Architecture=arm64 -o Debug::NoLocking=1 \
       "${want[@]}" >"$ARM64_DIR/download.log" 2>&1) ||
      { tail -20 "$ARM64_DIR/download.log" >&2; log "download failed"; exit 1; }
  fi
  log "unpacking $(wc -l <"$list") packages into $ARM64_SYSROOT"
  rm -rf "$ARM64_SYSROOT"
  # Debian 12's merged /usr: the packages' /lib files land in /usr/lib.
  mkdir -p "$ARM64_SYSROOT/usr/lib" "$ARM64_SYSROOT/usr/bin" "$ARM64_SYSROOT/usr/sbin"
  ln -s usr/lib "$ARM64_SYSROOT/lib"
  ln -s usr/bin "$ARM64_SYSROOT/bin"
  ln -s usr/sbin "$ARM64_SYSROOT/sbin"
  local shlibs=$ARM64_SYSROOT/.shlibs deb
  : >"$shlibs"
  while IFS= read -r spec; do
    name=${spec%%:*}; arch=${spec#*:}; arch=${arch%%=*}; version=${spec#*=}
    deb=$debs/${name}_${version//:/%3a}_${arch}.deb
    dpkg-deb --fsys-tarfile "$deb" | tar -x --keep-directory-symlink -C "$ARM64_SYSROOT"
    arm64_index_shlibs "$deb" "$name" "$version" >>"$shlibs"
  done <"$list"
  # Absolute links (libm.so -> /lib/...) point into the sysroot instead.
  local l
  find "$ARM64_SYSROOT" -type l -lname '/*' -print | while IFS= read -r l; do
    ln -sfrn "$ARM64_SYSROOT$(readlink "$l")" "$l"
  done
  # What libblas3's and liblapack3's postinst would make with update-alternatives.
  local lib=$ARM64_SYSROOT/usr/lib/$ARM64_TRIPLET
  ln -sf blas/libblas.so.3 "$lib/libblas.so.3"
  ln -sf lapack/liblapack.so.3 "$lib/liblapack.so.3"
  cp "$list" "$ARM64_SYSROOT/.packages"
}

# "SONAME DEPENDENCY" lines for the shared libraries one package ships, from its shlibs or
# symbols control file (what dpkg-shlibdeps reads; it cannot run here: the packages are not in
# a dpkg database). From a symbols file: at least the version unpacked (Debian 12's), where
# dpkg-shlibdeps would take the oldest version with every symbol used.
arm64_index_shlibs() {
  local deb=$1 name=$2 version=$3 ctrl
  ctrl=$(mktemp -d)
  dpkg-deb --ctrl-tarfile "$deb" | tar -x -C "$ctrl" 2>/dev/null || true
  # dpkg-shlibdeps reads a symbols file first, a shlibs file where there is none.
  if [ -f "$ctrl/symbols" ]; then
    local upstream=${version#*:}
    upstream=${upstream%-*}
    awk -v v="$upstream" '/^[^ |*#]/ { print $1 " " $2 " (>= " v ")" }' "$ctrl/symbols"
  elif [ -f "$ctrl/shlibs" ]; then
    # "libopencv_core 406 libopencv-core406 (>= 4.6.0+dfsg)" -> libopencv_core.so.406 ...
    awk '$1 !~ /:$/ && NF >= 3 { lib = $1; ver = $2; $1 = ""; $2 = "";
         sub(/^ +/, ""); print lib ".so." ver " " $0 }' "$ctrl/shlibs"
  fi
  rm -rf "$ctrl"
}

# The Depends of the binaries' NEEDED libraries, as dpkg-shlibdeps would write them.
arm64_depends() {
  local soname dep out=()
  for soname in $(readelf -d "$@" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | sort -u); do
    dep=$(awk -v s="$soname" '$1 == s { $1 = ""; sub(/^ +/, ""); print; exit }' \
          "$ARM64_SYSROOT/.shlibs")
    [ -n "$dep" ] || { log "no package ships $soname in the arm64 sysroot"; exit 1; }
    out+=("$dep")
  done
  printf '%s\n' "${out[@]}" | sort -u | paste -sd, | sed 's/,/, /g'
}

arm64_configure() {
  local launcher=()
  if command -v ccache >/dev/null; then
    export CCACHE_BASEDIR=$ROOT CCACHE_NOHASHDIR=1
    launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)
  fi
  local synth=()
  # Rendering the fixture sequences under emulation takes many minutes and checks nothing the
  # generator's own test does not: the host build's generator renders them.
  if [ -x "$HOST_BUILD/tools/synth/stereodist-synth" ]; then
    synth=(-DSTEREODIST_FIXTURE_SYNTH="$HOST_BUILD/tools/synth/stereodist-synth")
  fi
  # Tests are listed when ctest runs (under qemu), not after each link.
  cmake -S "$ROOT" -B "$ARM64_BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_TOOLCHAIN_FILE="$ROOT/packaging/toolchain-arm64.cmake" \
    -DSTEREODIST_SYSROOT="$ARM64_SYSROOT" -DCMAKE_INSTALL_PREFIX=/usr \
    -DSTEREODIST_INSTALL_SYSCONFDIR=/etc -DCMAKE_GTEST_DISCOVER_TESTS_DISCOVERY_MODE=PRE_TEST \
    "${synth[@]}" "${launcher[@]}" >/dev/null
}

arm64_deb() {
  cmake --build "$ARM64_BUILD" -j"$JOBS" --target stereodist stereodist-synth
  local bins=("$ARM64_BUILD/src/app/stereodist" "$ARM64_BUILD/tools/synth/stereodist-synth")
  # The package's own Depends (adduser, opencv-data) and those of the libraries it links.
  local own deps
  own=$(sed -n 's/^set(CPACK_DEBIAN_PACKAGE_DEPENDS "\(.*\)")$/\1/p' "$ARM64_BUILD/CPackConfig.cmake")
  deps=$(arm64_depends "${bins[@]}")
  rm -f "$ARM64_BUILD"/stereodist_*.deb
  (cd "$ARM64_BUILD" && cpack -G DEB -D CPACK_STRIP_FILES=ON \
     -D CPACK_DEBIAN_PACKAGE_ARCHITECTURE=arm64 -D CPACK_DEBIAN_PACKAGE_SHLIBDEPS=OFF \
     -D "CPACK_DEBIAN_PACKAGE_DEPENDS=${own:+$own, }$deps" >/dev/null)
  local deb
  deb=$(ls "$ARM64_BUILD"/stereodist_*_arm64.deb)
  cp "$deb" "$ARM64_DIR/"
  ARM64_DEB="$ARM64_DIR/$(basename "$deb")"
  log "wrote $ARM64_DEB"
  dpkg-deb --info "$ARM64_DEB" | sed -n '/Package:/,$p' >&2
}

# As on a Raspberry Pi 4's core (toolchain-arm64.cmake says why).
arm64_run() { qemu-aarch64-static -cpu cortex-a72 -L "$ARM64_SYSROOT" "$@"; }

# The demo replay under qemu, its JSONL against the host build's on the same session.
arm64_demo() {
  local arm=$ARM64_DIR/demo_arm64.jsonl host=$ARM64_DIR/demo_x86-64.jsonl
  arm64_run "$ARM64_BUILD/src/app/stereodist" --version
  arm64_run "$ARM64_BUILD/src/app/stereodist" run --replay "$ROOT/config/demo" --pace fast \
    --format jsonl >"$arm"
  [ "$(grep -c '"frame"' "$arm")" -gt 0 ] || { log "no JSON lines from the demo replay under qemu"; exit 1; }
  log "demo replay under qemu: $(wc -l <"$arm") lines"
  if [ -x "$HOST_BUILD/src/app/stereodist" ]; then
    "$HOST_BUILD/src/app/stereodist" run --replay "$ROOT/config/demo" --pace fast \
      --format jsonl >"$host"
    if cmp -s "$arm" "$host"; then
      log "demo JSONL: arm64 and x86-64 identical ($(wc -l <"$arm") lines)"
    else
      log "demo JSONL differs between arm64 and x86-64:"
      diff "$host" "$arm" | head -20 >&2
      exit 1
    fi
  else
    log "no $HOST_BUILD/src/app/stereodist: demo JSONL not compared with x86-64"
  fi
}

# The unit tests under qemu: every program that holds one (target stereodist_unit_tests), or
# only the test programs STEREODIST_ARM64_TESTS names (ctest runs the built ones; an unbuilt
# program's placeholder has no label).
arm64_tests() {
  # shellcheck disable=SC2206
  local targets=(${STEREODIST_ARM64_TESTS:-stereodist_unit_tests})
  cmake --build "$ARM64_BUILD" -j"$JOBS" --target "${targets[@]}"
  local start
  start=$(date +%s)
  # shellcheck disable=SC2086
  ctest --test-dir "$ARM64_BUILD" --output-on-failure -j"$JOBS" ${STEREODIST_ARM64_CTEST:--L unit}
  log "unit tests under qemu took $(( $(date +%s) - start )) s"
}

arm64_main() {
  command -v readelf >/dev/null || { log "--arch arm64 needs binutils (readelf)"; exit 2; }
  arm64_host_tools
  arm64_sysroot
  arm64_configure
  arm64_deb
  arm64_demo
  arm64_tests
}
