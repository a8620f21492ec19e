#!/usr/bin/env bash
# The Python package's tests: builds and installs the wheel (scripts/setup-python.sh), builds the
# `asvm` CLI they compare against (or takes the one ASVM_CLI names), runs pytest on asvm-py/tests.
#   scripts/test-python.sh [pytest args]
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
"$ROOT/scripts/setup-python.sh"
if [ -z "${ASVM_CLI:-}" ]; then
  cargo build --release -q -p asvm-train --bin asvm
  ASVM_CLI=${CARGO_TARGET_DIR:-$ROOT/target}/release/asvm
fi
[ -x "$ASVM_CLI" ] || { echo "test-python: ASVM_CLI=$ASVM_CLI is not an executable" >&2; exit 1; }
ASVM_CLI=$(realpath "$ASVM_CLI")
export ASVM_CLI
# Run from the tests' folder so that `import asvm` is the installed package, not the source tree.
cd "$ROOT/asvm-py/tests"
exec "$ROOT/asvm-py/.venv/bin/python" -m pytest -q -p no:cacheprovider "$@" .
