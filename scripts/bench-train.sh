#!/usr/bin/env bash
# Training time and peak memory against the number of points, full and working-set solvers, on
# the built-in curved 2-D 4-attractor example. Writes target/bench-train/results.csv.
#   scripts/bench-train.sh [DEMOS_PER_CLASS ...]   (100 samples per demo; default 5 10 20 40 70)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p asvm-train --bin asvm
asvm=target/release/asvm
out=target/bench-train
mkdir -p "$out"
demos=("$@"); [ ${#demos[@]} -gt 0 ] || demos=(5 10 20 40 70)
echo "points,solver,seconds,peak_rss_mb" > "$out/results.csv"
for d in "${demos[@]}"; do
  $asvm example curved-2d --demos "$d" -o "$out/d$d.csv" 2>/dev/null
  points=$((d * 4 * 100))
  for solver in full working-set; do
    # The full dense QP past ~4000 variables per class needs minutes and GBs: skip it there.
    if [ "$solver" = full ] && [ "$points" -gt 4000 ]; then continue; fi
    /usr/bin/time -f "%e %M" -o "$out/time.txt" \
      $asvm fit "$out/d$d.csv" -o "$out/m$d-$solver.asvm" --solver "$solver" --base-ds linear > "$out/fit-$d-$solver.txt" 2>&1
    read -r secs kb < "$out/time.txt"
    echo "$points,$solver,$secs,$((kb / 1024))" | tee -a "$out/results.csv"
  done
done
