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

scripts/apt-need setup libopenblas-dev libgfortran-12-dev
echo "setup: ready (cargo install --path asvm-train puts asvm on PATH)"
