#!/usr/bin/env bash
# The test command of the README: installs the independent tools the tests check outputs
# against (a Python venv with the official MCAP reader), then runs every test of the workspace
# and ends with the total over all test binaries. Extra arguments go to cargo test
# (e.g. scripts/test.sh -p quadtwin-model).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-test-tools.sh
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
cargo test --workspace "$@" 2>&1 | tee "$log" || status=$?
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($i ~ /^passed;?$/) p += $(i-1); if ($i ~ /^failed;?$/) f += $(i-1) } }
     END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
