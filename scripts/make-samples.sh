#!/usr/bin/env bash
# Regenerates the committed sample recordings in data/recordings/ from their scenarios.
# Run it after a deliberate change to the model or the recorder, and commit the result
# (the e2e test `committed_samples_are_what_the_simulator_writes_now` checks they match).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo build --release -q -p quadtwin-twin
mkdir -p data/recordings
for name in paper-circle paper-circle-faults; do
    ./target/release/quadtwin sim "data/scenarios/$name.toml" --out "data/recordings/$name.mcap" --truth-every 4 >/dev/null
    echo "data/recordings/$name.mcap: $(stat -c %s "data/recordings/$name.mcap") bytes"
done
