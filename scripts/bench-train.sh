#!/usr/bin/env bash
# Training time and peak memory against the number of points, full and working-set solvers, on
# the built-in curved 2-D 4-attractor example (linear base DS, `--sigma 0.3 --C 10`: a fixed σ,
# the one of the figures in BENCHMARKS.md, not the data's σ that `asvm fit` takes without
# --sigma, which changes with the size of the set). Appends nothing: writes $OUT/results.csv
# (default target/bench-train) with one row per run. The solver alone: without the certification
# search (`--no-certify`; scripts/bench-certify.sh measures that).
#
#   scripts/bench-train.sh [POINTS ...]      default: 500 1000 2000 4000 8000 16000 28000
#
# POINTS = 4 classes × demos × samples per demo: up to 2000 points 5 demos per class of
# POINTS/20 samples, beyond that POINTS/400 demos of 100 samples.
# Environment: SIGMA (default 0.3), REPS (runs per size up to 4000 points, default 3; larger
# sizes run once), FULL_MAX (largest size given to the full solver, default 2000: a full dense
# solve of 4000 points needs ~10 min and ~3 GB, 28,000 points would need ~(28000/2000)³ ≈ 2700×
# the 2000-point time).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
nice -n 10 cargo build --release -q -p asvm-train --bin asvm
asvm="$target/release/asvm"
out="${OUT:-target/bench-train}"
sigma="${SIGMA:-0.3}"
reps="${REPS:-3}"
full_max="${FULL_MAX:-2000}"
mkdir -p "$out"
sizes=("$@"); [ ${#sizes[@]} -gt 0 ] || sizes=(500 1000 2000 4000 8000 16000 28000)
echo "points,solver,run,seconds,peak_rss_mb,svs" > "$out/results.csv"
for p in "${sizes[@]}"; do
  if [ "$p" -le 2000 ]; then demos=5; samples=$((p / 20)); else demos=$((p / 400)); samples=100; fi
  $asvm example curved-2d --demos "$demos" --samples "$samples" -o "$out/p$p.csv" 2>/dev/null
  n=$(( $(wc -l < "$out/p$p.csv") - 1 ))
  runs=$reps; [ "$p" -le 4000 ] || runs=1
  for solver in full working-set; do
    if [ "$solver" = full ] && [ "$p" -gt "$full_max" ]; then continue; fi
    for r in $(seq 1 "$runs"); do
      /usr/bin/time -f "%e %M" -o "$out/time.txt" \
        nice -n 10 $asvm fit "$out/p$p.csv" -o "$out/m$p-$solver.asvm" --solver "$solver" --base-ds linear --no-certify \
        --sigma "$sigma" --C 10 \
        > "$out/fit-$p-$solver.txt" 2>&1
      read -r secs kb < "$out/time.txt"
      svs=$(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); print(sum(c['solve']['alpha_svs']+c['solve']['beta_svs'] for c in r['classes']))" "$out/m$p-$solver.asvm.report.json" 2>/dev/null || echo "")
      echo "$n,$solver,$r,$secs,$((kb / 1024)),$svs" | tee -a "$out/results.csv"
    done
  done
done
