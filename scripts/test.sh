#!/usr/bin/env bash
# The test command of the README: installs the independent tools the tests check outputs
# against (a Python venv with the official MCAP reader), then runs every test of the workspace.
# Extra arguments go to cargo test (e.g. scripts/test.sh -p quadtwin-model).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup-test-tools.sh
cargo test --workspace "$@"
