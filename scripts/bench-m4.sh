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
# --- The controller step's worst case and its f64-free path (issue #14 item 3) ---
# The guest searched the step's worst case (firmware-sim/m4-bench/src/worst.rs) and failed the run
# if its SysTick estimate exceeded 50,000 instructions; here: its summary, and that nothing the
# step can call is a soft-float f64 routine (a walk of the call graph from the step functions in
# the disassembly).
python3 - "$out/m4-out.txt" <<'PY'
import sys
ws = {}
worst = []
for line in open(sys.argv[1]):
    f = line.strip().split(",", 7)
    if f[0] == "ws":
        ws[f[1]] = f[2:]
    elif f[0] == "w":
        worst.append(f)
if "sampled" not in ws or "climbed" not in ws or not worst:
    sys.exit("bench-m4: the worst-step search printed no result")
n, running, capped, smax = ws["sampled"]
print(f"worst step: {n} sampled states ({running} running, {capped} hit an IK cap), slowest ~{smax} insns;"
      f" {ws['climbed'][0]} climbing moves, slowest ~{ws['climbed'][1]} insns (SysTick, ±40)")
for f in worst[:3]:
    print(f"  #{f[1]}: ~{f[2]} insns, {f[3]}, {f[4]} solves, {f[5]} sweeps, capped {f[6]}, held {f[7].split(',')[0]}")
PY
objdump=$(command -v llvm-objdump || command -v arm-none-eabi-objdump || true)
if [ -z "$objdump" ]; then
  echo "bench-m4: no llvm-objdump or arm-none-eabi-objdump: cannot check the step for f64 calls" >&2
  exit 1
fi
"$objdump" -d --no-show-raw-insn "$elf" > "$out/m4-disasm.txt"
python3 - "$out/m4-disasm.txt" <<'PY'
import re, sys
funcs, cur = {}, None
for line in open(sys.argv[1]):
    m = re.match(r"^[0-9a-f]+ <(.+)>:$", line)
    if m:
        if not m.group(1).startswith("$"):  # $t/$d: mapping symbols inside a function
            cur = m.group(1)
            funcs[cur] = set()
        continue
    m = re.search(r"\s(?:bl|blx|b|b\.w)\s+0x[0-9a-f]+ <([^+>]+)", line)
    if cur and m and m.group(1) != cur:
        funcs[cur].add(m.group(1))
# The controller's step (main.rs, worst.rs) and the firmware node's whole cycle (flash.rs).
roots = [f for f in funcs if re.search(r"step_call|cycle_call", f)]
if not any("step_call" in f for f in roots) or not any("cycle_call" in f for f in roots):
    sys.exit("bench-m4: no step_call or no cycle_call function in the disassembly")
seen, todo, via = set(roots), list(roots), {}
while todo:
    f = todo.pop()
    for g in funcs.get(f, ()):
        if g not in seen:
            seen.add(g)
            via[g] = f
            todo.append(g)
soft = sorted(f for f in seen if re.match(r"__aeabi_d|__aeabi_[fl]2d|__aeabi_[iu]2d|__(add|sub|mul|div)df3|__(eq|ne|lt|le|gt|ge|un)df2|__(fix|float)\w*df|__extendsfdf2|__truncdfsf2", f))
def chain(f):
    out = [f]
    while out[-1] in via:
        out.append(via[out[-1]])
    return " <- ".join(out)
if soft:
    sys.exit("bench-m4: the step or the cycle reaches soft-float f64: " + "; ".join(chain(f) for f in soft))
print(f"step and cycle: {len(seen)} functions reachable from {len(roots)} step/cycle functions, no soft-float f64 among them")
PY
# --- end of the worst-case section ---

# --- Model flash: in-place decode, sliced check, no control gap (issue #14 items 1 and 2) ---
# The guest (firmware-sim/m4-bench/src/flash.rs) failed the run if a stack of decode, verify or
# activation exceeded 8 KiB, if the flash added more than a quarter of the median cycle to a
# control cycle, or if any cycle of the flash took more than 1.25x the median (SysTick); here: its
# figures (instructions by SysTick, ±40, until the exact counts below).
python3 - "$out/m4-out.txt" "$out/m4-flash.csv" <<'PY'
import csv, sys
stack, image, slices, cycles = {}, {}, {}, {}
for line in open(sys.argv[1]):
    f = line.strip().split(",")
    if f[0] == "r" and f[1] == "stack":
        stack[f[2]] = int(f[3])
    elif f[0] == "r" and f[1] == "flash" and f[2].startswith("image-"):
        image[f[2][6:]] = int(f[3])
    elif f[0] == "f" and f[1] == "slices":
        slices[f[2]] = (int(f[3]), int(f[4]), int(f[5]))
    elif f[0] == "f" and f[1] == "cycles":
        cycles[f[2]] = f[3:]
if not slices or not cycles:
    sys.exit("bench-m4: the model-flash benchmark printed no result")
with open(sys.argv[2], "w", newline="") as fh:
    w = csv.writer(fh)
    w.writerow(["profile", "image_bytes", "stack_decode", "stack_verify", "stack_slice", "stack_activate", "slices",
                "largest_slice_insns", "budget"])
    for p, (n, big, budget) in slices.items():
        w.writerow([p, image[p], stack[f"decode-{p}"], stack[f"verify-{p}"], stack[f"work-slice-{p}"],
                    stack[f"activate-{p}"], n, big, budget])
print("model flash, per profile (full capacity): stack of decode / verify / a slice / activation; slices of the check")
for p, (n, big, budget) in slices.items():
    print(f"  {p:20} {image[p]:>7} B image: {stack[f'decode-{p}']:>5} / {stack[f'verify-{p}']:>5} /"
          f" {stack[f'work-slice-{p}']:>5} / {stack[f'activate-{p}']:>4} B stack; {n} slices of {budget} units,"
          f" largest ~{big} insns")
for p, c in cycles.items():
    n, med, big, ratio, cost, cost_ratio, fl, pre_max = c
    print(f"  flash while running, {p}: median cycle ~{med}, largest of the {fl} cycles of the flash ~{big}"
          f" ({float(ratio):.3f}x; before the flash the largest was ~{pre_max}), the flash's own cost at most"
          f" ~{cost} insns ({float(cost_ratio):.3f}x the median)")
    if float(cost_ratio) > 0.25:
        sys.exit(f"bench-m4: the flash added more than a quarter of the median cycle ({p})")
    if float(ratio) > 1.25:
        sys.exit(f"bench-m4: a cycle of the flash took more than 1.25x the median cycle ({p})")
if max(stack[k] for k in stack if k.split("-")[0] in ("decode", "verify", "activate")) > 8192:
    sys.exit("bench-m4: a stack of decode, verify or activation exceeds 8 KiB")
PY
# --- end of the model-flash section ---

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
    if what in ("flash", "fw-cycle"):
        continue  # the model flash's own section, below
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
# --- The worst step, counted exactly (issue #14 item 3) ---
python3 - "$out/m4-raw.csv" <<'PY'
import csv, sys
rows = [r for r in csv.DictReader(open(sys.argv[1])) if r["what"] == "worst-step"]
if not rows:
    sys.exit("bench-m4: no worst-step measurement")
worst = max(float(r["insns"]) for r in rows)
print(f"worst step (exact, {len(rows)} slowest states found): {worst:g} insns (limit 50000)")
if worst > 50000:
    sys.exit("bench-m4: the controller step's worst case exceeds 50,000 instructions")
PY
# --- Model flash, counted exactly (issue #14 items 1 and 2) ---
python3 - "$out/m4-raw.csv" <<'PY'
import csv, statistics, sys
calls, runs = {}, {}
for r in csv.reader(open(sys.argv[1])):
    if r[0] == "flash":
        calls[(r[2], r[1])] = int(float(r[3]))
    elif r[0] == "fw-cycle":
        runs.setdefault(r[1], {}).setdefault(r[2], {})[int(r[4])] = (r[3], int(float(r[5])))
if not calls or not runs:
    sys.exit("bench-m4: no exact model-flash measurement")
print("model flash (exact): instructions of decode (Model::read_into) / verify (verify_image) / activation")
for p in dict.fromkeys(k[0] for k in calls):
    print(f"  {p:20} {calls[(p, 'decode')]:>10,} / {calls[(p, 'verify')]:>10,} / {calls[(p, 'activate')]:>5,}")
for p, r in runs.items():
    fl, base = r["flash"], r["base"]
    med = statistics.median(c for ph, c in fl.values() if ph == "pre")
    during = {k: c for k, (ph, c) in fl.items() if ph == "flash"}
    k_big = max(during, key=during.get)
    cost = {k: c - base[k][1] for k, c in during.items() if k in base}
    k_cost = max(cost, key=cost.get)
    print(f"  flash while running, {p}: median cycle {med:,.0f}; largest cycle of the flash {during[k_big]:,}"
          f" ({during[k_big] / med:.3f}x; {base[k_big][1]:,} at that cycle without the flash); the flash's own"
          f" cost at most {cost[k_cost]:,} ({cost[k_cost] / med:.3f}x the median)")
    if cost[k_cost] > 0.25 * med:
        sys.exit(f"bench-m4: the flash added more than a quarter of the median cycle ({p}, exact)")
    if during[k_big] > 1.25 * med:
        sys.exit(f"bench-m4: a cycle of the flash took more than 1.25x the median cycle ({p}, exact)")
PY
