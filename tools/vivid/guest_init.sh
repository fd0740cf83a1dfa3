#!/bin/busybox sh
# /init of the vivid test VM (see tools/vivid/vivid_vm.sh). Mounts the pseudo file systems,
# loads the modules (vivid with the parameters given on the kernel command line), mounts the
# host root read-only and the results folder read-write over 9p, runs
# RESULTS/guest_cmd.sh chrooted into the host root, stores its exit code in RESULTS/rc and
# powers off.
/bin/busybox mkdir -p /bin /sbin /usr/bin /usr/sbin
/bin/busybox --install -s
export PATH=/bin:/sbin:/usr/bin:/usr/sbin

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mkdir -p /tmp && mount -t tmpfs tmpfs /tmp

# Our words on the kernel command line (busybox insmod ignores vivid.param=...):
#   sdvivid=a=1+b=0x1,0x1   vivid's module parameters, '+' separating them
#   sdresults=/abs/path     where the results share is bound inside the host root
vivid_params=""
results_path=""
keep_paths=""
for word in $(cat /proc/cmdline); do
  case "$word" in
    sdvivid=*) vivid_params=$(echo "${word#sdvivid=}" | tr '+' ' ') ;;
    sdresults=*) results_path="${word#sdresults=}" ;;
    sdkeep=*) keep_paths="${word#sdkeep=}" ;;
  esac
done

fail() {
  echo "STEREODIST-GUEST-ERROR: $*"
  poweroff -f
}

while read -r mod; do
  case "$mod" in
    */vivid.ko) insmod "/modules/$mod" $vivid_params || fail "insmod vivid $vivid_params" ;;
    *) insmod "/modules/$mod" || fail "insmod $mod" ;;
  esac
done < /modules/order

mkdir -p /host /results
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,ro,cache=loose hostroot /host ||
  fail "mount hostroot"
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 results /results || fail "mount results"

# vivid registers its nodes asynchronously to us; wait for the first one (at most 5 s).
i=0
while [ ! -e /dev/video0 ] && [ $i -lt 50 ]; do sleep 0.1; i=$((i + 1)); done

mount --bind /dev /host/dev
mount --bind /proc /host/proc
mount --bind /sys /host/sys
# Folders of the host under /tmp or /run (the checkout, the build) would vanish under the
# tmpfs mounts below: hold them on a side mount point and bind them back afterwards.
n=0
kept=""
for p in $(echo "$keep_paths" | tr ':' ' '); do
  case "$p" in
    /tmp/* | /run/*)
      n=$((n + 1))
      mkdir -p "/keep$n" && mount --bind "/host$p" "/keep$n" && kept="$kept $n:$p"
      ;;
  esac
done
mount -t tmpfs tmpfs /host/tmp
mount -t tmpfs tmpfs /host/run
for entry in $kept; do
  mkdir -p "/host${entry#*:}" && mount --bind "/keep${entry%%:*}" "/host${entry#*:}" ||
    fail "bind ${entry#*:}"
done
# A results folder under /tmp or /run lies inside the tmpfs just mounted: create it there.
mkdir -p "/host$results_path" 2>/dev/null
mount --bind /results "/host$results_path" || fail "bind results to $results_path"

echo "STEREODIST-GUEST-START"
chroot /host /usr/bin/env -i PATH=/usr/local/bin:/usr/bin:/bin:/usr/sbin:/sbin HOME=/tmp \
  STEREODIST_IN_VM=1 STEREODIST_VM_RESULTS="$results_path" \
  /bin/sh -c "cd '$results_path' && exec /bin/sh '$results_path/guest_cmd.sh'" \
  > /results/guest_output.log 2>&1
rc=$?
echo "$rc" > /results/rc
sync
umount "/host$results_path" 2>/dev/null
umount /results 2>/dev/null
echo "STEREODIST-GUEST-RC=$rc"
poweroff -f
