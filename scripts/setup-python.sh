#!/usr/bin/env bash
# The Python package's environment: a venv (asvm-py/.venv) with maturin, numpy and the optional
# and test dependencies (scipy, scikit-learn, matplotlib, pytest), then the `asvm` package built
# from this checkout (maturin, release) and installed into it. Idempotent: the venv is remade only
# when this script changed or the venv is broken; the package is rebuilt every time (cargo skips
# what is up to date).
#
#   scripts/setup-python.sh          # then: . asvm-py/.venv/bin/activate; python -c 'import asvm'
#
# Prints the wheel's path and size.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
VENV=$ROOT/asvm-py/.venv
PYTHON=${ASVM_PYTHON:-python3}
say() { echo "setup-python: $*" >&2; }

key="$(sha256sum "$0" | cut -d' ' -f1) $ROOT $("$PYTHON" -c 'import sys; print(sys.version.split()[0])')"
stamp=$VENV/.asvm-stamp
if ! { [ -x "$VENV/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "$key" ] \
       && "$VENV/bin/python" -c 'import numpy, scipy, sklearn, matplotlib, pytest' 2>/dev/null; }; then
  t0=$SECONDS
  rm -rf "$VENV"
  say "creating $VENV"
  "$PYTHON" -m venv "$VENV"
  "$VENV/bin/python" -m pip install -q --upgrade pip </dev/null
  "$VENV/bin/python" -m pip install -q "maturin>=1.8,<2" "numpy>=1.21" "scipy>=1.7" "scikit-learn>=1.3" \
    "matplotlib>=3.5" "pytest>=7" </dev/null
  echo "$key" >"$stamp"
  say "venv ready in $((SECONDS - t0)) s"
fi

t0=$SECONDS
rm -rf "$ROOT/target/wheels"
"$VENV/bin/maturin" build --release --quiet -m "$ROOT/asvm-py/Cargo.toml" -i "$VENV/bin/python" \
  -o "$ROOT/target/wheels" </dev/null >&2
wheel=$(ls "$ROOT"/target/wheels/asvm-*.whl)
"$VENV/bin/python" -m pip install -q --force-reinstall --no-deps "$wheel" </dev/null
say "installed $(basename "$wheel") ($(stat -c %s "$wheel") bytes) in $((SECONDS - t0)) s"
