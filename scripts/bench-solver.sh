#!/usr/bin/env bash
# The QP solvers side by side (issue #20): `asvm fit --no-certify --base-ds linear` wall time,
# peak RSS and outcome on the sizes of the issue's table, for the default solver (SMO, then the
# exact polish or clarabel's working set from its point), clarabel's working set and clarabel's
# full solve (up to 2,000 points), and, if OLD_ASVM names a binary of an earlier version, that
# binary's default solver. Writes $OUT/results.csv (default target/bench-solver).
#
#   scripts/bench-solver.sh [SET ...]   sets: c360 c2000 r1372 r28000 (default: all)
#
#   c360    asvm example curved-2d --demos 3 --samples 30, σ = 0.3, C = 10
#   c2000   asvm example curved-2d (5 × 100 per class), σ = 0.3, C = 10
#   r1372   asvm example recorded --points 1372, σ = 0.01, C = 1000
#   r28000  asvm example recorded (4 × 7 × 1,000), σ = 0.012 (a tenth of the attractor
#           spacing), C = 1000
#
# Environment: REPS (runs per set and solver, default 3 up to 2,000 points, 1 beyond),
# OLD_ASVM (an earlier `asvm` binary), TIMEOUT (seconds per run, default 900; a run that
# times out is recorded as `timeout`).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
nice -n 10 cargo build --release -q -p asvm-train --bin asvm
asvm="$PWD/$target/release/asvm"
out="${OUT:-target/bench-solver}"
tmo="${TIMEOUT:-900}"
mkdir -p "$out"
sets=("$@"); [ ${#sets[@]} -gt 0 ] || sets=(c360 c2000 r1372 r28000)
echo "set,points,solver,run,outcome,seconds,peak_rss_mb,qp_seconds,svs" > "$out/results.csv"
for s in "${sets[@]}"; do
  case "$s" in
    c360) "$asvm" example curved-2d --demos 3 --samples 30 -o "$out/$s.csv" >/dev/null; args=(--sigma 0.3 --C 10) ;;
    c2000) "$asvm" example curved-2d -o "$out/$s.csv" >/dev/null; args=(--sigma 0.3 --C 10) ;;
    r1372) "$asvm" example recorded --points 1372 -o "$out/$s.csv" >/dev/null; args=(--sigma 0.01 --C 1000) ;;
    r28000) "$asvm" example recorded -o "$out/$s.csv" >/dev/null; args=(--sigma 0.012 --C 1000) ;;
    *) echo "unknown set $s (c360 c2000 r1372 r28000)" >&2; exit 2 ;;
  esac
  n=$(( $(wc -l < "$out/$s.csv") - 1 ))
  reps="${REPS:-3}"; [ "$n" -le 2000 ] || reps=1
  solvers=(smo working-set)
  [ "$n" -le 2000 ] && solvers+=(full)
  [ -n "${OLD_ASVM:-}" ] && solvers+=(old-default)
  for solver in "${solvers[@]}"; do
    for r in $(seq 1 "$reps"); do
      if [ "$solver" = old-default ]; then cmd=("$OLD_ASVM" fit); sflag=(); else cmd=("$asvm" fit); sflag=(--solver "$solver"); fi
      rm -f "$out/m.asvm" "$out/m.asvm.report.json"
      set +e
      /usr/bin/time -f "%e %M" -o "$out/time.txt" timeout "$tmo" nice -n 5 "${cmd[@]}" "$out/$s.csv" -o "$out/m.asvm" \
        "${args[@]}" --base-ds linear --no-certify "${sflag[@]}" > "$out/fit-$s-$solver-$r.txt" 2>&1
      rc=$?
      set -e
      read -r secs kb < <(tail -n 1 "$out/time.txt")
      case $rc in 0) outcome=ok ;; 124) outcome=timeout ;; *) outcome="failed($rc)" ;; esac
      qp=""; svs=""
      if [ -f "$out/m.asvm.report.json" ]; then
        read -r qp svs < <(python3 -c "import json,sys; r=json.load(open(sys.argv[1])); c=r['classes']; print(round(sum(x['solve']['seconds'] for x in c),3), sum(x['solve']['alpha_svs']+x['solve']['beta_svs'] for x in c))" "$out/m.asvm.report.json")
      fi
      echo "$s,$n,$solver,$r,$outcome,$secs,$((kb / 1024)),$qp,$svs" | tee -a "$out/results.csv"
    done
  done
done
