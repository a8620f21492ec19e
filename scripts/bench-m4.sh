#!/usr/bin/env bash
# Builds firmware-sim/m4-bench (thumbv7em-none-eabihf) and runs it on QEMU's mps2-an386
# (Cortex-M4F) with the qemu-insncount TCG plugin: executed instructions per evaluation and per
# controller step, the painted-stack high-water marks and the model sizes.
#
#   scripts/bench-m4.sh [--check]
#
# Writes target/bench/m4-raw.csv (one row per measured call), target/bench/m4.csv (median, min,
# max per configuration) and prints a summary. The plugin source is $QEMU_INSNCOUNT/insncount.c
# (default ../shared/tools/qemu-insncount). With --check (CI), or when the plugin source is not
# there, it only checks that the binary builds and runs to its success exit on QEMU.
# Exit status: non-zero if the build, the QEMU run or any call on the board failed.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
check=0; [ "${1:-}" = --check ] && check=1
crate=firmware-sim/m4-bench
out="${BENCH_OUT:-target/bench}"
mkdir -p "$out"
plugin_src="${QEMU_INSNCOUNT:-$root/../shared/tools/qemu-insncount}/insncount.c"
tdir="${M4_TARGET_DIR:-$root/$crate/target}"

(cd "$crate" && CARGO_TARGET_DIR="$tdir" nice -n 10 cargo build --release --locked -q)
elf="$tdir/thumbv7em-none-eabihf/release/m4-bench"
qemu=(qemu-system-arm -cpu cortex-m4 -machine mps2-an386 -nographic -monitor none -serial none
      -semihosting-config enable=on,target=native -icount shift=0)

use_plugin=1
if [ $check = 1 ] || [ ! -f "$plugin_src" ]; then
  [ $check = 1 ] || echo "bench-m4: no plugin source at $plugin_src: run only, no instruction counts" >&2
  use_plugin=0
fi
log="$out/m4-plugin.log"
rm -f "$log"
if [ $use_plugin = 1 ]; then
  so="$tdir/libinsncount.so"
  [ "$so" -nt "$plugin_src" ] || gcc -shared -fPIC -O2 -o "$so" "$plugin_src"
  addr=0x$(nm "$elf" | awk '$3 == "BENCH_MARK" { print $1 }')
  qemu+=(-plugin "$so,marker=$addr" -d plugin -D "$log")
fi
status=0
timeout 600 "${qemu[@]}" -kernel "$elf" > "$out/m4-out.txt" || status=$?
if [ $status -ne 0 ] || ! grep -q '^done,' "$out/m4-out.txt" || grep -q '^FAIL' "$out/m4-out.txt"; then
  echo "bench-m4: the run on qemu-system-arm failed (exit $status):" >&2
  grep -E '^(FAIL|done)' "$out/m4-out.txt" >&2 || tail -5 "$out/m4-out.txt" >&2
  exit 1
fi
if [ $use_plugin = 0 ]; then
  echo "bench-m4: ran to completion on qemu-system-arm ($(grep '^done,' "$out/m4-out.txt"))"
  exit 0
fi

python3 - "$out/m4-out.txt" "$log" "$out" <<'PY'
import csv, re, statistics, sys
out_txt, log, outdir = sys.argv[1:4]
labels, results, kernel_check = {}, [], None
for line in open(out_txt):
    f = line.strip().split(",")
    if f[0] == "m":
        labels[int(f[1])] = f[2:]
    elif f[0] == "r":
        results.append(f[1:])
    elif f[0] == "k":
        kernel_check = (int(f[1]), int(f[2]))
    elif f[0] == "done":
        total = int(f[1])
marks = {}
for line in open(log):
    m = re.match(r"marker write #(\d+) -> #(\d+): (\d+) insns", line)
    if m:
        marks[int(m.group(1))] = int(m.group(3))
nmarks = len(marks) + 1
offset = nmarks - 2 * total  # marker writes before the first measurement (0 expected)
if offset < 0 or len(labels) != total:
    sys.exit(f"bench-m4: {nmarks} marker writes for {total} measurements")
counts = {k: marks[2 * k + offset] for k in labels}
calib = statistics.median(c for k, c in counts.items() if labels[k][0] == "calib")
groups = {}
with open(f"{outdir}/m4-raw.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["what", "scalar", "n", "s", "index", "insns"])
    for k in sorted(labels):
        lab = labels[k]
        if lab[0] == "calib":
            continue
        insns = counts[k] - calib
        key = tuple(lab[:-1])
        groups.setdefault(key, []).append(insns)
        row = lab + [insns]
        if lab[0] == "step":
            row = ["step", "f32", "3", "100", lab[1], insns]
        w.writerow(row)
M = 3
rows = []
for key, v in groups.items():
    med = statistics.median(v)
    what = key[0]
    if what == "step":
        # The first step latches the orientation hold; report the steady state and the first.
        first, v = v[0], v[1:]
        med = statistics.median(v)
        rows.append(["step", "f32", 3, 100, len(v), med, min(v), max(v), "", first])
    elif what == "eval":
        s = int(key[3])
        rows.append(["eval", key[1], int(key[2]), s, len(v), med, min(v), max(v), round(med / (M * s), 2), ""])
    elif what == "part":
        rows.append(["part:" + key[1], "f32", 3, 100, len(v), med, min(v), max(v), "", ""])
    else:
        rows.append([what, key[1], int(key[2]), int(key[3]), len(v), med, min(v), max(v), "", ""])
with open(f"{outdir}/m4.csv", "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["what", "scalar", "n", "s", "calls", "median_insns", "min_insns", "max_insns", "insns_per_sv_class", "first_call"])
    w.writerows(rows)
    for r in results:
        w.writerow([r[0] + ":" + r[1], "", "", "", "", r[2], "", "", "", ""])
print(f"bracket overhead {calib:g} insns (subtracted)")
print(f"{'what':16} {'T':4} {'N':>2} {'S':>4} {'median':>10} {'min':>10} {'max':>10} {'/SV/class':>10}")
for r in rows:
    print(f"{r[0]:16} {r[1]:4} {r[2]:>2} {r[3]:>4} {r[5]:>10g} {r[6]:>10} {r[7]:>10} {str(r[8]):>10}")
ev = {(r[1], r[2], r[3]): r[5] for r in rows if r[0] == "eval"}
for t in ("f32", "f64"):
    for n in (2, 3):
        if (t, n, 100) in ev and (t, n, 500) in ev:
            print(f"marginal cost {t} N={n}: {(ev[(t, n, 500)] - ev[(t, n, 100)]) / (400 * M):.1f} insns per SV per class")
for r in results:
    print(f"{r[0]} {r[1]}: {r[2]} bytes")
if kernel_check:
    print(f"M4 kernel vs portable loop: {kernel_check[0]} evaluations compared, {kernel_check[1]} differ")
PY
