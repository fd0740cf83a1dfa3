#!/bin/bash
# Boots Debian's own kernel under qemu-system-x86_64 (TCG, no KVM) with the vivid virtual
# video driver loaded and runs a command inside it, chrooted into this machine's root (shared
# read-only over 9p), so the project's own binaries run against real V4L2 devices.
#
#   vivid_vm.sh --cache DIR --results DIR [--vivid "n_devs=2 node_types=0x1,0x1 ..."]
#               [--timeout SECONDS] -- COMMAND [ARGS...]
#
# COMMAND runs in the guest with the results folder (read-write, same path as on the host) as
# its working directory and STEREODIST_IN_VM=1 in its environment. Everything built (the
# kernel unpacked from the resolved linux-image package, the uncompressed vmlinux, the
# initramfs) is cached under --cache and rebuilt only when the package or the init changes.
#
# STEREODIST_QEMU names the qemu binary (default qemu-system-x86_64).
#
# Exit status: COMMAND's exit status; 77 if the VM cannot run here (no qemu, no static
# busybox, kernel package not available), with the reason in RESULTS/skip_reason and on
# stderr; 3 if the VM did not report a result (boot failure, timeout; see RESULTS/console.log).
set -u -o pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
cache=""
results=""
vivid_params="n_devs=2 node_types=0x1,0x1 num_inputs=1,1 input_types=0x0,0x0"
timeout_s=240
while [ $# -gt 0 ]; do
  case "$1" in
    --cache) cache=$2; shift 2 ;;
    --results) results=$2; shift 2 ;;
    --vivid) vivid_params=$2; shift 2 ;;
    --timeout) timeout_s=$2; shift 2 ;;
    --) shift; break ;;
    *) echo "vivid_vm.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
if [ -z "$cache" ] || [ -z "$results" ] || [ $# -eq 0 ]; then
  echo "usage: vivid_vm.sh --cache DIR --results DIR [--vivid PARAMS] [--timeout S] -- CMD..." >&2
  exit 2
fi
mkdir -p "$cache" "$results" || exit 3
cache=$(cd "$cache" && pwd)
results=$(cd "$results" && pwd)
rm -f "$results/rc" "$results/skip_reason" "$results/guest_output.log" "$results/console.log"

log() { echo "vivid_vm: $*" >&2; }
skip() {
  echo "$*" > "$results/skip_reason"
  log "skipped: $*"
  exit 77
}
fail() {
  log "error: $*"
  exit 3
}

qemu=${STEREODIST_QEMU:-qemu-system-x86_64}  # overridable, e.g. to check the skip path
command -v "$qemu" > /dev/null || skip "$qemu is not installed (apt-get install qemu-system-x86)"
[ -x /bin/busybox ] && ! ldd /bin/busybox > /dev/null 2>&1 ||
  skip "no static /bin/busybox (install busybox-static)"
for tool in cpio gzip xz depmod modprobe dpkg apt-cache; do
  command -v $tool > /dev/null || skip "$tool is not installed"
done

# --- kernel: resolve the image package linux-image-amd64 points at today, never pin it.
pkg=$(apt-cache depends linux-image-amd64 2> /dev/null |
  awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
kdir=""
if [ -n "$pkg" ] && [ -f "$cache/$pkg/ready" ]; then
  kdir="$cache/$pkg"
elif [ -n "$pkg" ]; then
  log "preparing $pkg (download, unpack, depmod)"
  rm -rf "$cache/$pkg.tmp" && mkdir -p "$cache/$pkg.tmp/deb" || fail "cannot create $cache"
  if (cd "$cache/$pkg.tmp/deb" && apt-get download "$pkg" > download.log 2>&1); then
    tmp="$cache/$pkg.tmp"
    dpkg -x "$tmp"/deb/*.deb "$tmp/root" || fail "dpkg -x $pkg"
    rm -rf "$tmp/deb"
    kver=$(ls "$tmp/root/lib/modules" | head -1)
    depmod -b "$tmp/root" "$kver" || fail "depmod $kver"
    # The bzImage carries an XZ stream; unpacked, qemu boots it through its PVH entry (faster).
    vmlinuz="$tmp/root/boot/vmlinuz-$kver"
    off=$(grep -abo $'\xfd7zXZ' "$vmlinuz" | head -1 | cut -d: -f1)
    if [ -n "$off" ]; then
      # xz reports trailing data after the stream; the output is complete.
      tail -c +$((off + 1)) "$vmlinuz" | xz -dc > "$tmp/vmlinux" 2> /dev/null
      file_magic=$(head -c 4 "$tmp/vmlinux" | od -An -c | tr -d ' ')
      [ "$file_magic" = "177ELF" ] || cp "$vmlinuz" "$tmp/vmlinux"
    else
      cp "$vmlinuz" "$tmp/vmlinux"
    fi
    echo "$kver" > "$tmp/kver"
    touch "$tmp/ready"
    rm -rf "$cache/$pkg" && mv "$tmp" "$cache/$pkg" || fail "cannot store $cache/$pkg"
    kdir="$cache/$pkg"
  else
    log "apt-get download $pkg failed: $(tail -1 "$cache/$pkg.tmp/deb/download.log")"
    rm -rf "$cache/$pkg.tmp"
  fi
fi
if [ -z "$kdir" ]; then
  # Offline: fall back to the newest kernel prepared earlier, if any.
  kdir=$(ls -d "$cache"/linux-image-*/ready 2> /dev/null | sort -V | tail -1)
  kdir=${kdir%/ready}
  [ -n "$kdir" ] || skip "kernel package ${pkg:-linux-image-*} not resolvable or downloadable"
  log "using cached $(basename "$kdir")"
fi
kver=$(cat "$kdir/kver")

# --- initramfs: static busybox, the modules in load order, our /init.
initrd="$kdir/initramfs.cpio.gz"
if [ ! -f "$initrd" ] || [ "$here/guest_init.sh" -nt "$initrd" ] || [ "$0" -nt "$initrd" ]; then
  log "building initramfs"
  stage="$kdir/initramfs.tmp"
  rm -rf "$stage" && mkdir -p "$stage"/{bin,dev,proc,sys,tmp,modules} || fail "mkdir $stage"
  cp /bin/busybox "$stage/bin/busybox"
  cp "$here/guest_init.sh" "$stage/init" && chmod 755 "$stage/init"
  : > "$stage/modules/order"
  for m in vivid virtio_pci 9pnet_virtio 9p; do
    modprobe -d "$kdir/root" -S "$kver" --show-depends "$m" | awk '$1 == "insmod" {print $2}'
  done | awk '!seen[$0]++' | while read -r ko; do
    rel=${ko#"$kdir/root/lib/modules/$kver/"}
    mkdir -p "$stage/modules/$(dirname "$rel")"
    cp "$ko" "$stage/modules/$rel"
    echo "$rel" >> "$stage/modules/order"
  done
  grep -q 'vivid.ko$' "$stage/modules/order" || fail "vivid module not found in $kver"
  (cd "$stage" && find . -print0 | cpio --null -o -H newc --quiet | gzip -1) > "$initrd.tmp" &&
    mv "$initrd.tmp" "$initrd" || fail "cpio"
  rm -rf "$stage"
fi

# --- run
{
  echo "#!/bin/sh"
  printf '%q ' "$@"
  echo
} > "$results/guest_cmd.sh"
params_word=$(echo "$vivid_params" | tr ' ' '+')
# The guest mounts fresh tmpfs over /tmp and /run; a checkout or build folder under them (CI
# may clone there) must stay visible, so the guest re-binds these paths after mounting.
repo_root=$(cd "$(dirname "$0")/../.." && pwd)
keep_word="$repo_root:$(cd "$results/../.." && pwd)"
log "booting $kver (vivid $vivid_params)"
start=$(date +%s.%N)
timeout --kill-after=5 "$timeout_s" "$qemu" \
  -m 1024 -smp 2 -accel tcg,thread=multi -nographic -no-reboot -nodefaults \
  -serial "file:$results/console.log" -monitor none \
  -kernel "$kdir/vmlinux" -initrd "$initrd" \
  -append "console=ttyS0 panic=-1 quiet loglevel=4 sdvivid=$params_word sdresults=$results sdkeep=$keep_word" \
  -virtfs local,path=/,mount_tag=hostroot,readonly=on,multidevs=remap,security_model=none \
  -virtfs "local,path=$results,mount_tag=results,security_model=none" \
  < /dev/null > "$results/qemu.log" 2>&1
qrc=$?
end=$(date +%s.%N)
log "VM ran $(echo "$end - $start" | bc 2> /dev/null || echo '?') s (qemu exit $qrc)"
if grep -q "STEREODIST-GUEST-ERROR" "$results/console.log" 2> /dev/null; then
  fail "$(grep -a -o 'STEREODIST-GUEST-ERROR.*' "$results/console.log" | head -1)"
fi
if [ ! -s "$results/rc" ]; then
  [ $qrc -eq 124 ] && fail "VM timed out after ${timeout_s}s; see $results/console.log"
  fail "VM gave no result (qemu exit $qrc); see $results/console.log and qemu.log"
fi
exit "$(cat "$results/rc")"
