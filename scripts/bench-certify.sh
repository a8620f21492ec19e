#!/usr/bin/env bash
# What certification costs: `asvm fit --sigma 0.8` of each built-in set with the certification
# search (the default) and without it (`--no-certify`), runs alternating, and what each
# certificate says. Writes $OUT/results.csv (default target/bench-certify), one row per run:
#
#   set,points,certify,run,seconds,peak_rss_mb,certified,fractions,virtual_constraints
#
# (fractions: per class converged/starts of the certificate's grid, '/'-separated; empty without
# certification). The built-in curved-2d set is the 2,000-point set.
#
#   scripts/bench-certify.sh [SET ...]      default: curved-2d straight-2d curved-3d straight-3d
#
# Environment: REPS (runs per set and mode, default 3), SIGMA (default 0.8).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
nice -n 10 cargo build --release -q -p asvm-train --bin asvm
asvm="$target/release/asvm"
out="${OUT:-target/bench-certify}"
reps="${REPS:-3}"
sigma="${SIGMA:-0.8}"
mkdir -p "$out"
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(curved-2d straight-2d curved-3d straight-3d)
echo "set,points,certify,run,seconds,peak_rss_mb,certified,fractions,virtual_constraints" > "$out/results.csv"
for s in "${sets[@]}"; do
  $asvm example "$s" -o "$out/$s.csv" 2>/dev/null
  n=$(( $(wc -l < "$out/$s.csv") - 1 ))
  for r in $(seq 1 "$reps"); do
    modes=(on off); [ $((r % 2)) = 1 ] || modes=(off on)
    for mode in "${modes[@]}"; do
      flag=(); [ "$mode" = on ] || flag=(--no-certify)
      m="$out/m-$s-$mode.asvm"
      /usr/bin/time -f "%e %M" -o "$out/time.txt" \
        nice -n 10 "$asvm" fit "$out/$s.csv" -o "$m" --sigma "$sigma" "${flag[@]}" > "$out/fit-$s-$mode.txt" 2>&1
      read -r secs kb < "$out/time.txt"
      cert=$(python3 - "$m.report.json" <<'EOF'
import json, sys
c = json.load(open(sys.argv[1]))["certificate"]
if c is None:
    print(",,")
else:
    f = "/".join(f"{k['converged']}:{k['starts']}" for k in c["classes"])
    print(f"{str(c['certified']).lower()},{f},{sum(k['virtual_constraints'] for k in c['classes'])}")
EOF
)
      echo "$s,$n,$mode,$r,$secs,$((kb / 1024)),$cert" | tee -a "$out/results.csv"
    done
  done
done
