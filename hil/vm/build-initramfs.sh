#!/usr/bin/env bash
# Build the small initramfs that boots a stock Debian kernel under QEMU into the host's own root.
#
#   hil/vm/build-initramfs.sh KERNEL_VERSION OUTPUT.cpio.gz
#
# Contents: static busybox, the virtio-pci + 9p modules of that kernel (decompressed when .xz/.zst),
# and an /init that loads them, mounts the host root (9p tag "hostroot", read-only) at /newroot,
# moves /proc /sys /dev into it and switch_roots to the program named by `hil_init=` on the kernel
# command line (hil/vm/guest.sh). Any failure powers the VM off at once, so the host sees no exit
# code instead of waiting for the timeout.
set -euo pipefail
KVER=${1:?usage: build-initramfs.sh KERNEL_VERSION OUTPUT.cpio.gz}
OUT=${2:?usage: build-initramfs.sh KERNEL_VERSION OUTPUT.cpio.gz}
MODDIR=/lib/modules/$KVER
BUSYBOX=${HIL_BUSYBOX:-/bin/busybox}
die() { echo "build-initramfs: $*" >&2; exit 1; }

[ -d "$MODDIR" ] || die "no modules for kernel $KVER in $MODDIR (apt-get install linux-image-amd64)"
[ -x "$BUSYBOX" ] || die "no busybox at $BUSYBOX (apt-get install busybox-static)"
file_out=$(LC_ALL=C od -An -c -N4 "$BUSYBOX" | tr -d ' ')
[ "$file_out" = '177ELF' ] || die "$BUSYBOX is not an ELF binary"
if LC_ALL=C readelf -l "$BUSYBOX" 2>/dev/null | grep -q 'INTERP'; then
  die "$BUSYBOX is dynamically linked; need busybox-static"
fi
for t in cpio gzip; do command -v $t >/dev/null || die "$t missing (apt-get install cpio gzip)"; done

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p "$work"/{bin,dev,proc,sys,newroot,mods}
cp "$BUSYBOX" "$work/bin/busybox"
ln -s busybox "$work/bin/sh"

# Modules in dependency order. Prefer modprobe's own resolution; the fixed list is the order that
# was checked by hand for Debian 12's 6.1 kernel (virtio before virtio_ring fails).
MODS=()
MODPROBE=$(command -v modprobe || echo /sbin/modprobe)
if [ -x "$MODPROBE" ]; then
  for m in virtio_pci 9pnet_virtio 9p; do
    while read -r kind path _; do
      [ "$kind" = insmod ] && MODS+=("$path")
    done < <("$MODPROBE" --show-depends --set-version="$KVER" "$m" 2>/dev/null || true)
  done
fi
if [ ${#MODS[@]} -eq 0 ]; then
  for m in virtio_ring virtio virtio_pci_modern_dev virtio_pci_legacy_dev virtio_pci netfs fscache \
           9pnet 9pnet_virtio 9p; do
    f=$(find "$MODDIR/kernel" -name "$m.ko" -o -name "$m.ko.xz" -o -name "$m.ko.zst" -o -name "$m.ko.gz" | head -1)
    if [ -n "$f" ]; then MODS+=("$f")
    elif grep -q "/$m.ko" "$MODDIR/modules.builtin" 2>/dev/null; then :
    else die "module $m not found for $KVER"; fi
  done
fi
order=()
for f in "${MODS[@]}"; do
  base=$(basename "$f"); name=${base%%.ko*}.ko
  [ -e "$work/mods/$name" ] && continue   # modprobe lists shared deps once per module asked for
  case "$f" in
    *.ko.xz) xz -dc "$f" >"$work/mods/$name" ;;
    *.ko.zst) zstd -qdc "$f" >"$work/mods/$name" ;;
    *.ko.gz) gzip -dc "$f" >"$work/mods/$name" ;;
    *) cp "$f" "$work/mods/$name" ;;
  esac
  order+=("$name")
done
printf '%s\n' "${order[@]}" >"$work/mods/order"

cat >"$work/init" <<'INIT'
#!/bin/sh
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
exec </dev/console >/dev/console 2>&1
fail() { echo "hil-initramfs: FAIL: $*"; poweroff -f; sleep 5; echo o >/proc/sysrq-trigger; }
for m in $(cat /mods/order); do insmod "/mods/$m" || fail "insmod $m"; done
# cache=loose: the shared root is read-only and does not change under a run, so page and dentry
# caching are safe, and they make imports over 9p several times faster.
mount -t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=512000 hostroot /newroot \
  || mount -t 9p -o trans=virtio,version=9p2000.L,ro hostroot /newroot || fail "mount hostroot"
target=
for arg in $(cat /proc/cmdline); do
  case "$arg" in hil_init=*) target=${arg#hil_init=} ;; esac
done
[ -n "$target" ] || fail "no hil_init= on the kernel command line"
[ -e "/newroot$target" ] || fail "hil_init=$target not found in the host root"
for d in proc sys dev; do mount --move "/$d" "/newroot/$d" || fail "move /$d"; done
exec switch_root /newroot "$target"
INIT
chmod +x "$work/init"

mkdir -p "$(dirname "$OUT")"
( cd "$work" && find . -print0 | LC_ALL=C sort -z | cpio --null -o -H newc --quiet --owner=0:0 ) \
  | gzip -6 >"$OUT.tmp"
mv "$OUT.tmp" "$OUT"
echo "build-initramfs: $OUT ($(du -h "$OUT" | cut -f1), kernel $KVER, modules: ${order[*]%.ko})" >&2
