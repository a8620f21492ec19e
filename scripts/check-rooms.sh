#!/usr/bin/env bash
# The crates' boundaries (issue #14 item 5), from cargo's own dependency graph:
# - what a board links, asvm-firmware, depends on neither the simulation (firmware-sim) nor the
#   Linux programs (asvm-linux), nor on any std-only crate they use;
# - the trainer, asvm-train, pulls no CAN crate (socketcan, nix, asvm-linux) unless built with its
#   feature `flash`.
# Exit status: 1 naming the offending edge, 0 when every boundary holds.
set -euo pipefail
cd "$(dirname "$0")/.."
fail=0
deps() { cargo tree -q "$@" -e normal --prefix none | awk '{print $1}' | sort -u; }
bad=$(deps -p asvm-firmware | grep -xE 'firmware-sim|asvm-linux|asvm-train|socketcan|nix|ctrlc|std' || true)
if [ -n "$bad" ]; then echo "check-rooms: asvm-firmware depends on: $bad" >&2; fail=1; fi
bad=$(deps -p asvm-train | grep -xE 'asvm-linux|socketcan|nix' || true)
if [ -n "$bad" ]; then echo "check-rooms: asvm-train (default features) depends on: $bad" >&2; fail=1; fi
# The check can fail: with `flash` the trainer must reach SocketCAN (on Linux).
if [ "$(uname -s)" = Linux ] && ! deps -p asvm-train --features flash | grep -qx socketcan; then
  echo "check-rooms: asvm-train --features flash does not reach socketcan: the check above proves nothing" >&2
  fail=1
fi
[ $fail = 0 ] && echo "check-rooms: asvm-firmware links neither the simulation nor the Linux programs; asvm-train has no CAN crate by default"
exit $fail
