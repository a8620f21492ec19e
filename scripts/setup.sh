#!/usr/bin/env bash
# What the trainer and the main job need, on a Debian/Ubuntu machine with rustup's Rust
# (≥ 1.89): Debian's OpenBLAS, which clarabel's PSD cones link (libopenblas-dev libgfortran-12-dev).
# Nothing else: the tests' extras (the Cortex-M4F target, QEMU, a Linux kernel image for the
# CAN-in-the-loop VM, the Python venvs) are installed by scripts/setup-test.sh, which the test
# command runs. Idempotent and non-interactive; uses sudo for apt when not root.
set -euo pipefail
cd "$(dirname "$0")/.."

command -v cargo >/dev/null || {
  echo "setup: no cargo on PATH: install Rust with rustup (https://rustup.rs), then run this again" >&2
  exit 1
}

need=()
for p in libopenblas-dev libgfortran-12-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "setup: installing ${need[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi
echo "setup: ready (cargo install --path asvm-train puts asvm on PATH)"
