#!/usr/bin/env bash
# Installs the tools that the tests use as independent readers, in a Python venv: the official
# `mcap` reader and its ROS 2 decoder (ingest tests), and the Rerun SDK and CLI `rerun`
# (rerun-sdk, the same version as the `rerun` crate; twin/tests/rerun_output/ decodes and
# verifies the .rrd/.rbl files with it), and OptiTrack's Python NatNet SDK (natnetsdk, the
# reference depacketizer the NatNet codec is cross-checked against); and headless Chromium with
# the DevTools client and image library that drive it (scripts/pytools/browser_shot.py: the
# web viewer and HTML report screenshots), Chromium through apt-get when missing and root.
# Idempotent and quiet: it prints only when something fails.
#
#   QUADTWIN_VENV  where to put the venv (default: <repo>/.venv)
set -euo pipefail

repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${QUADTWIN_VENV:-$repo_root/.venv}"

# Pinned so that the reader we check against does not change under us.
requirements=("mcap==1.6.0" "mcap-ros2-support==0.6.0" "rerun-sdk==0.36.3")
# The independent protobuf writer of the Foxglove fixtures (scripts/pytools/write_foxglove_fixture.py).
requirements+=("mcap-protobuf-support==0.6.0" "foxglove-schemas-protobuf==0.4.0" "protobuf==7.37.0")
# OptiTrack's own NatNet depacketizer (scripts/pytools/natnet_decode.py; ingest/tests/natnet).
requirements+=("natnetsdk==4.1.1")
# Chromium's DevTools protocol client and the screenshots' pixel checks (browser_shot.py).
requirements+=("websocket-client==1.9.2" "pillow==13.0.0")
# The writers of the rosbag2 and Foxglove recordings the replay is tested on (scripts/pytools/
# write_rosbag2.py: rosbags' rosbag2 writer, mcap storage, split and compressed bags;
# write_foxglove_sdk.py: Foxglove's own SDK).
requirements+=("rosbags==0.11.9" "foxglove-sdk==0.30.3")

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

# Headless Chromium for the browser tests (the Debian package; CI runs as root on Debian).
if ! command -v chromium >/dev/null 2>&1; then
    if [[ "$(id -u)" == 0 ]] && command -v apt-get >/dev/null 2>&1; then
        run_quietly apt-get update
        run_quietly env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium
    else
        echo "setup-test-tools: chromium is missing; install it (apt-get install chromium) as root" >&2
        exit 1
    fi
fi
