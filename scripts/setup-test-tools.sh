#!/usr/bin/env bash
# Installs the tools that the ingest tests use as an independent MCAP reader:
# a Python venv with the official `mcap` reader and its ROS 2 decoder.
# Idempotent and quiet: it prints only when something fails.
#
#   QUADTWIN_VENV  where to put the venv (default: <repo>/.venv)
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${QUADTWIN_VENV:-$repo_root/.venv}"

# Pinned so that the reader we check against does not change under us.
requirements=("mcap==1.6.0" "mcap-ros2-support==0.6.0")

log="$(mktemp)"
trap 'rm -f "$log"' EXIT

run_quietly() {
    if ! "$@" >"$log" 2>&1; then
        echo "setup-test-tools: failed: $*" >&2
        cat "$log" >&2
        exit 1
    fi
}

if [[ ! -x "$venv/bin/python" ]]; then
    run_quietly python3 -m venv "$venv"
fi

# Install only when a pinned version is missing, so a second run needs no network.
installed_ok() {
    "$venv/bin/python" - "${requirements[@]}" <<'PY'
import sys
from importlib.metadata import PackageNotFoundError, version

for requirement in sys.argv[1:]:
    name, wanted = requirement.split("==")
    try:
        if version(name) != wanted:
            sys.exit(1)
    except PackageNotFoundError:
        sys.exit(1)
PY
}

if ! installed_ok; then
    run_quietly "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "${requirements[@]}"
fi
