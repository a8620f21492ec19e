#!/bin/bash
# PID 1 inside the QEMU guest, started by the initramfs's switch_root into the host's root
# (shared read-only over 9p). Sets up real vcan interfaces, runs the same pytest suite as on the
# host, and leaves its results in the writable share, then powers off.
#
# Kernel command line: hil_out=<results dir, the host path of the writable 9p share "outdir">.
# Everything else comes from <results>/vm/guest.env, written by hil/run:
#   HIL_REPO_ROOT, HIL_ARM_BUS, HIL_BASE_BUS, other HIL_* variables, PYTEST_ARGS=( ... ).
# Writes <results>/vm/{booted,exit_code,timings,guest.log} and <results>/{pytest.txt,junit.xml}.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
export LANG=C.UTF-8
uptime_s() { cut -d' ' -f1 /proc/uptime; }
BOOT_S=$(uptime_s)
log() { echo "hil-guest: $*" >/dev/console; [ -n "${VMDIR:-}" ] && echo "[$(uptime_s)] $*" >>"$VMDIR/guest.log"; }
halt() {
  sync
  busybox poweroff -f 2>/dev/null || poweroff -f -f 2>/dev/null
  echo o >/proc/sysrq-trigger
  sleep 10
  exit 1 # PID 1 exiting panics the kernel; panic=-1 + -no-reboot end QEMU
}
die() { log "FAIL: $*"; [ -n "${VMDIR:-}" ] && echo "$*" >"$VMDIR/error"; halt; }

OUT=
for arg in $(cat /proc/cmdline); do
  case "$arg" in hil_out=*) OUT=${arg#hil_out=} ;; esac
done
[ -n "$OUT" ] || die "no hil_out= on the kernel command line"

# Writable scratch space. The root is read-only; /tmp gets a tmpfs unless the repo or the results
# live under /tmp (a tmpfs there would hide them), in which case TMPDIR points at /run/hil-tmp.
mount -t tmpfs -o mode=755 tmpfs /run || die "mount /run"
mkdir -p /dev/shm /dev/pts && mount -t tmpfs -o mode=1777 tmpfs /dev/shm
mount -t devpts devpts /dev/pts 2>/dev/null
REPO_OF_SELF=$(cd "$(dirname "$0")/../.." && pwd)   # $0 = <repo>/hil/vm/guest.sh
case "$OUT/ $REPO_OF_SELF/" in
  /tmp/*|*" /tmp/"*) mkdir -p /run/hil-tmp; chmod 1777 /run/hil-tmp; export TMPDIR=/run/hil-tmp ;;
  *) mount -t tmpfs -o mode=1777 tmpfs /tmp || die "mount /tmp"; export TMPDIR=/tmp ;;
esac

mount -t 9p -o trans=virtio,version=9p2000.L,msize=512000 outdir "$OUT" 2>/dev/null \
  || mount -t 9p -o trans=virtio,version=9p2000.L outdir "$OUT" || die "mount results share at $OUT"
VMDIR=$OUT/vm
mkdir -p "$VMDIR"
echo "$BOOT_S" >"$VMDIR/booted"
log "booted in ${BOOT_S}s (guest clock), kernel $(uname -r), $(nproc) CPUs"

[ -f "$VMDIR/guest.env" ] || die "missing $VMDIR/guest.env"
PYTEST_ARGS=()
# shellcheck disable=SC1091
. "$VMDIR/guest.env"
[ -n "${HIL_REPO_ROOT:-}" ] || die "HIL_REPO_ROOT not set by guest.env"
export HOME=$TMPDIR/home XDG_CACHE_HOME=$TMPDIR/home/.cache
mkdir -p "$HOME"
export PYTHONDONTWRITEBYTECODE=1 HIL_BACKEND=vm
# The tests and the programs write to guest RAM while they run (copied to the results share after
# each test): a 9p write waits for the host, and a program blocked on it would miss its cycles.
export HIL_WORK_DIR=$TMPDIR/hil-work
mkdir -p "$HIL_WORK_DIR"
log "clock: ${HIL_VM_CLOCK:-?}, clocksource $(cat /sys/devices/system/clocksource/clocksource0/current_clocksource 2>/dev/null)"

# Real CAN: modules from the host root's /lib/modules for this (Debian) kernel.
for m in can can_raw can_dev vcan; do
  modprobe "$m" 2>>"$VMDIR/guest.log" || [ "$m" = can_dev ] || die "modprobe $m failed (kernel $(uname -r))"
done
ip link set lo up
for ifname in "${HIL_ARM_BUS:-vcan0}" "${HIL_BASE_BUS:-vcan1}"; do
  ip link add dev "$ifname" type vcan || die "ip link add $ifname type vcan"
  ip link set "$ifname" mtu 72 || die "ip link set $ifname mtu 72"
  ip link set up "$ifname" || die "ip link set up $ifname"
done
ip -details link show type vcan >>"$VMDIR/guest.log" 2>&1
log "vcan ready: ${HIL_ARM_BUS:-vcan0} ${HIL_BASE_BUS:-vcan1} (mtu 72)"

PY=$HIL_REPO_ROOT/hil/.venv/bin/python
# Only check that the interpreter starts (importing the packages here would cost ~15 s under TCG;
# pytest reports a missing package itself).
"$PY" -c 'import sys' 2>>"$VMDIR/guest.log" \
  || die "venv python $PY ($(readlink -f "$PY" 2>&1)) does not run inside the guest"

log "venv ok: $PY -> $(readlink -f "$PY")"
log "running pytest ${PYTEST_ARGS[*]}"
T0=$(uptime_s)
cd "$HIL_REPO_ROOT/hil" || die "cd $HIL_REPO_ROOT/hil"
"$PY" -m pytest -p no:cacheprovider --junitxml="$OUT/junit.xml" "${PYTEST_ARGS[@]}" \
  >"$OUT/pytest.txt" 2>&1 </dev/null
RC=$?
T1=$(uptime_s)
SUITE_S=$(awk -v a="$T0" -v b="$T1" 'BEGIN { printf "%.1f", b - a }')
printf 'boot_s=%s\nsuite_s=%s\n' "$BOOT_S" "$SUITE_S" >"$VMDIR/timings"
echo "$RC" >"$VMDIR/exit_code"
log "pytest exit code $RC, suite ${SUITE_S}s (guest clock)"
halt
