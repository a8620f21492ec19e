#!/usr/bin/env bash
# Builds the NUCLEO-G474RE board firmware (firmware-sim/nucleo-g474re: release, --locked,
# thumbv7em-none-eabihf) and prints its flash and RAM use by section (llvm-size -A), the largest
# RAM objects (llvm-nm), and the totals against the STM32G474RE: the program must fit flash bank 1
# (256 KB of the 512 KB; bank 2 holds the model store, 68 KB reserved) and its RAM the 128 KB with
# at least 16 KB left for the stack (memory.x asserts the same at link time).
#
#   scripts/board-size.sh
#
# BOARD_TARGET_DIR overrides the target directory (default: the crate's own target/).
# Exit status: non-zero if the build fails or the program does not fit.
set -euo pipefail
cd "$(dirname "$0")/.."
crate=firmware-sim/nucleo-g474re
tdir="${BOARD_TARGET_DIR:-$PWD/$crate/target}"

(cd "$crate" && CARGO_TARGET_DIR="$tdir" nice -n 10 cargo build --release --locked -q)
elf="$tdir/thumbv7em-none-eabihf/release/nucleo-g474re"

pick() { for t in "$@"; do command -v "$t" && return 0; done; return 1; }
size=$(pick llvm-size $(compgen -c llvm-size- | sort -rV) arm-none-eabi-size) ||
  { echo "board-size: no llvm-size (Debian's llvm: scripts/setup-test.sh) or arm-none-eabi-size" >&2; exit 1; }
nm=$(pick llvm-nm $(compgen -c llvm-nm- | sort -rV) arm-none-eabi-nm || true)

"$size" -A -d "$elf" > "$tdir/board-size.txt"
syms="$tdir/board-syms.txt"
if [ -n "$nm" ]; then "$nm" --size-sort -S -C "$elf" > "$syms"; else : > "$syms"; fi

python3 - "$tdir/board-size.txt" "$syms" <<'PY'
import sys

FLASH, BANK, FLASH_LEN = 0x0800_0000, 256 * 1024, 512 * 1024
MODEL_AREA = 68 * 1024
RAM, RAM_LEN, MIN_STACK = 0x2000_0000, 128 * 1024, 16 * 1024

rows = []
for line in open(sys.argv[1]):
    f = line.split()
    if len(f) == 3 and f[0].startswith(".") and f[1].isdigit():
        rows.append((f[0], int(f[1]), int(f[2])))
flash = ram = 0
print(f"{'section':<16}{'bytes':>9}  where")
for name, n, addr in rows:
    if n == 0 or name.startswith((".debug", ".comment", ".ARM")):
        continue
    if FLASH <= addr < FLASH + FLASH_LEN:
        where, flash = "flash", flash + n
    elif RAM <= addr < RAM + RAM_LEN:
        # .data is in RAM and its initial values in flash.
        where, ram = ("RAM + flash (initial values)", ram + n) if name == ".data" else ("RAM", ram + n)
        if name == ".data":
            flash += n
    else:
        where = f"elsewhere ({addr:#x})"
    print(f"{name:<16}{n:>9}  {where}")

big = []
for line in open(sys.argv[2]):
    f = line.split(None, 3)
    if len(f) == 4 and f[2] in "bBdD" and int(f[1], 16) >= 1024:
        big.append((int(f[1], 16), f[3].strip().rsplit("::h", 1)[0]))
if big:
    print("largest RAM objects:")
    for n, name in sorted(big, reverse=True)[:8]:
        print(f"  {n:>7}  {name}")

stack = RAM_LEN - ram
pct = lambda a, b: f"{100 * a / b:.1f}%"
print(f"flash: {flash} B of {BANK} B (bank 1, the program) = {pct(flash, BANK)}; "
      f"{flash + MODEL_AREA} B of {FLASH_LEN} B with the model store ({MODEL_AREA} B in bank 2) = "
      f"{pct(flash + MODEL_AREA, FLASH_LEN)}")
print(f"RAM:   {ram} B of {RAM_LEN} B = {pct(ram, RAM_LEN)}; {stack} B left for the stack (>= {MIN_STACK} B needed)")
bad = []
if flash > BANK:
    bad.append("the program does not fit flash bank 1")
if ram > RAM_LEN or stack < MIN_STACK:
    bad.append("RAM: less than 16 KB left for the stack")
if bad:
    sys.exit("board-size: " + "; ".join(bad))
PY
