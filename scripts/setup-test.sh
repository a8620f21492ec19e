#!/usr/bin/env bash
# Everything the test command (scripts/test-all) needs beyond the main job's scripts/setup.sh:
# the thumbv7em-none-eabihf target (the no_std cross-builds), qemu-system-arm (the bare-metal
# benchmark; and Debian's llvm for llvm-objdump, with which it checks the controller step's call
# graph for soft-float f64), and the CAN-in-the-loop harness's Debian packages and venv (scripts/setup-hil.sh:
# QEMU, a Debian kernel image with the CAN modules, python-can). The Python package's venv is made
# by scripts/test-python.sh. Idempotent and non-interactive.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh

rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf

need=()
for p in qemu-system-arm llvm; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "setup-test: installing ${need[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

scripts/setup-hil.sh
