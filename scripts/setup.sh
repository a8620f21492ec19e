#!/usr/bin/env bash
# Installs what the build and the tests need on a Debian machine with rustup: the Cortex-M4F
# target, the BLAS/LAPACK the SDP solver links, QEMU for the bare-metal and CAN-in-the-loop
# tests, and the Python venv of the HIL harness. Idempotent and non-interactive.
set -euo pipefail
cd "$(dirname "$0")/.."

rustup target list --installed | grep -qx thumbv7em-none-eabihf || rustup target add thumbv7em-none-eabihf

need=()
for p in libopenblas-dev libgfortran-12-dev qemu-system-arm; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || need+=("$p")
done
if [ ${#need[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "setup: installing ${need[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need[@]}" >/dev/null
fi

if [ -x scripts/setup-hil.sh ]; then
  scripts/setup-hil.sh
fi
