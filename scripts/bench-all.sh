#!/usr/bin/env bash
# Regenerates every figure of BENCHMARKS.md: the host benches (criterion: evaluation, parsing,
# controller step, small training runs), the Cortex-M4F instruction counts (QEMU), the training
# sweep, the Python package's figures (asvm-py/bench/bench.py), then the tables and plots
# (scripts/bench-plot.sh). About 35 minutes on the 2-core VM,
# most of it training. SKIP_TRAIN=1 leaves out both training parts (and keeps the last
# target/bench-train/results.csv).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
nice -n 10 cargo bench -p asvm-core --bench eval --bench parse
nice -n 10 cargo bench -p asvm-firmware --bench controller
[ "${SKIP_TRAIN:-0}" = 1 ] || nice -n 10 cargo bench -p asvm-train --bench train
scripts/bench-m4.sh
[ "${SKIP_TRAIN:-0}" = 1 ] || scripts/bench-train.sh
[ "${SKIP_TRAIN:-0}" = 1 ] || scripts/bench-certify.sh
# The Python package (~10 min with its 28,000-point fits; SKIP_TRAIN=1 leaves those out).
scripts/setup-python.sh
asvm-py/.venv/bin/python asvm-py/bench/bench.py $([ "${SKIP_TRAIN:-0}" = 1 ] && echo --skip-28k)
scripts/bench-plot.sh
