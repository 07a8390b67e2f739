#!/usr/bin/env bash
# Fuzzes the NatNet decoder (quadtwin_ingest::natnet::parse for every version, and a client
# Session fed the same bytes) with libFuzzer for a bounded time: ingest/fuzz, target
# natnet_parse.
#
#   scripts/fuzz-natnet.sh [SECONDS]     (default 60)
#
# cargo-fuzz needs a nightly toolchain: the script uses `nightly` if rustup has it (or can
# install it), and installs cargo-fuzz (`cargo install cargo-fuzz --locked`) if it is missing.
# Without nightly it says so and runs the stable fallback instead: the proptest random-input
# loops of `cargo test -p quadtwin-ingest --test natnet robustness`.
#
# The corpus grows in ingest/fuzz/corpus/natnet_parse (not committed); the committed seeds
# (valid datagrams of every version) are in ingest/fuzz/seeds/natnet_parse. A crash leaves its
# input in ingest/fuzz/artifacts/natnet_parse and makes the script fail.
set -euo pipefail

seconds="${1:-60}"
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo_root/ingest"

fallback() {
    echo "fuzz-natnet: $1" >&2
    echo "fuzz-natnet: running the stable fallback instead (proptest random inputs):" >&2
    exec cargo test -p quadtwin-ingest --test natnet robustness
}

if ! rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    if ! rustup toolchain install nightly --profile minimal >/dev/null 2>&1; then
        fallback "no nightly toolchain, and none could be installed; cargo-fuzz needs nightly."
    fi
fi

if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz-natnet: installing cargo-fuzz" >&2
    if ! cargo install cargo-fuzz --locked; then
        fallback "cargo-fuzz could not be installed."
    fi
fi

mkdir -p fuzz/corpus/natnet_parse
echo "fuzz-natnet: fuzzing natnet_parse for ${seconds} s" >&2
cargo +nightly fuzz run natnet_parse fuzz/corpus/natnet_parse fuzz/seeds/natnet_parse -- \
    -max_total_time="$seconds" -rss_limit_mb=2048 -max_len=65539 -print_final_stats=1
