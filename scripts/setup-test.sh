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

scripts/apt-need setup-test qemu-system-arm llvm

scripts/setup-hil.sh
