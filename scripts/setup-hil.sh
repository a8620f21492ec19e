#!/usr/bin/env bash
# Set up what the CAN-in-the-loop harness (hil/) needs. Idempotent and non-interactive; fast when
# everything is already there. Works as root with no stdin (CI) and on a developer's machine
# (uses `sudo -n` for apt when not root).
#
#   scripts/setup-hil.sh            # Debian packages for the VM path + the Python venv
#   HIL_SETUP_VM=0 scripts/setup-hil.sh   # venv only (the host kernel has vcan)
#
# The venv is hil/.venv with the package in hil/pyproject.toml (asvm_hil: python-can, cantools,
# pytest, numpy) installed editable, so edits to hil/src need no reinstall.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
HIL="$ROOT/hil"
VENV="$HIL/.venv"
SETUP_VM=${HIL_SETUP_VM:-1}
export DEBIAN_FRONTEND=noninteractive
say() { echo "setup-hil: $*" >&2; }

# --- Debian packages -------------------------------------------------------------------------
# qemu + a stock Debian kernel (with can/can_raw/vcan modules) + static busybox for the initramfs;
# kmod/iproute2 are used on the host (host-vcan path) and, through the shared root, in the guest.
pkgs=(iproute2 kmod)
if [ "$SETUP_VM" != 0 ]; then
  pkgs+=(qemu-system-x86 linux-image-amd64 busybox-static xz-utils cpio gzip coreutils)
fi
missing=()
for p in "${pkgs[@]}"; do
  if ! dpkg-query -W -f='${db:Status-Status}\n' "$p" 2>/dev/null | grep -qx installed; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=(); elif command -v sudo >/dev/null; then SUDO=(sudo -n); else
    say "FAIL: need root (or sudo) to install: ${missing[*]}"; exit 1; fi
  say "installing Debian packages: ${missing[*]}"
  t0=$SECONDS
  "${SUDO[@]}" apt-get update -q </dev/null
  # No recommends: linux-image-amd64 would pull firmware and apparmor, qemu a GUI.
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    -o Dpkg::Options::=--force-confdef -o Dpkg::Options::=--force-confold "${missing[@]}" </dev/null
  say "Debian packages installed in $((SECONDS - t0)) s"
fi

# --- Python venv ---------------------------------------------------------------------------------
# Reinstall only when the package definition changed or the venv is broken/moved. The stamp keys on
# pyproject.toml, the repo path (venv scripts hold absolute paths) and the interpreter.
PYTHON=${HIL_PYTHON:-python3}
key="$(sha256sum "$HIL/pyproject.toml" | cut -d' ' -f1) $HIL $("$PYTHON" -c 'import sys; print(sys.version.split()[0])')"
stamp="$VENV/.asvm-hil-stamp"
if [ -x "$VENV/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$key" ] \
   && "$VENV/bin/python" -c 'import can, cantools, pytest, numpy, asvm_hil' 2>/dev/null; then
  exit 0
fi
t0=$SECONDS
if ! [ -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c 'import sys' 2>/dev/null \
   || [ "$(cat "$stamp" 2>/dev/null | cut -d' ' -f2)" != "$HIL" ]; then
  rm -rf "$VENV"
  say "creating venv $VENV"
  "$PYTHON" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --disable-pip-version-check --no-input -e "$HIL" </dev/null
"$VENV/bin/python" -c 'import can, cantools, pytest, numpy, asvm_hil'
echo "$key" > "$stamp"
say "venv ready in $((SECONDS - t0)) s ($("$VENV/bin/python" -c 'import can, cantools, pytest, numpy; print("python-can", can.__version__, "cantools", cantools.__version__, "pytest", pytest.__version__, "numpy", numpy.__version__)'))"
