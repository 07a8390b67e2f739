#!/usr/bin/env bash
# Fuzzes quadtwin's decoders with libFuzzer (ingest/fuzz), each target for a bounded time:
#
#   natnet_parse  NatNet datagrams: quadtwin_ingest::natnet::parse for every version, and a client
#                 Session fed the same bytes.
#   mcap_read     whole MCAP files over an in-memory file: read_summary, FlightReader (by log time
#                 and by header stamp, reference channel on) and a bare PoseReader; what comes out
#                 must be finite with a unit attitude.
#   pose_decode   one message through every per-schema decoder: ROS 2 CDR poses, attitudes and
#                 reference points, Foxglove protobuf and JSON, the NamedPoseArray schema text.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]     (default 60 s each, every target)
#   FUZZ_RUNS=1000000 scripts/fuzz.sh 0 mcap_read     (a number of executions instead of a time)
#
# cargo-fuzz needs a nightly toolchain: the script uses `nightly` if rustup has it (or can
# install it), and installs cargo-fuzz (`cargo +nightly install cargo-fuzz --locked`) if it is
# missing. Without nightly it says so and runs the stable fallback instead: the proptest
# random-input loops of `cargo test --workspace --test natnet robustness` and the corruption
# suite `--test pose_reader corruption`.
#
# The corpora grow in ingest/fuzz/corpus/TARGET (not committed); the committed seeds are in
# ingest/fuzz/seeds/TARGET: valid datagrams of every NatNet version, and for the MCAP targets
# files of the official writers and their messages (scripts/pytools/fuzz_seeds.py). A crash
# leaves its input in ingest/fuzz/artifacts/TARGET and makes the script fail. The build lives in
# ingest/fuzz/target (several GB; `rm -rf ingest/fuzz/target` when done).
set -euo pipefail

seconds="${1:-60}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(natnet_parse mcap_read pose_decode)
fi
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo_root/ingest"

fallback() {
    echo "fuzz: $1" >&2
    echo "fuzz: running the stable fallback instead (proptest random inputs, corruption suite):" >&2
    cd "$repo_root"
    cargo test --workspace --test natnet robustness
    exec cargo test --workspace --test pose_reader corruption
}

if ! rustup toolchain list 2>/dev/null | grep -q '^nightly'; then
    if ! rustup toolchain install nightly --profile minimal >/dev/null 2>&1; then
        fallback "no nightly toolchain, and none could be installed; cargo-fuzz needs nightly."
    fi
fi

if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "fuzz: installing cargo-fuzz" >&2
    if ! cargo +nightly install cargo-fuzz --locked; then
        fallback "cargo-fuzz could not be installed."
    fi
fi

for target in "${targets[@]}"; do
    # NatNet datagrams up to their 64 KiB; MCAP files and messages up to 16 KiB (the seeds are
    # 5-13 KiB: small files keep the executions fast).
    max_len=16384
    if [ "$target" = natnet_parse ]; then
        max_len=65539
    fi
    limit=(-max_total_time="$seconds")
    if [ -n "${FUZZ_RUNS:-}" ]; then
        limit=(-runs="$FUZZ_RUNS")
    fi
    mkdir -p "fuzz/corpus/$target"
    echo "fuzz: fuzzing $target (${limit[*]})" >&2
    cargo +nightly fuzz run -O "$target" "fuzz/corpus/$target" "fuzz/seeds/$target" -- \
        "${limit[@]}" -rss_limit_mb=2048 -max_len="$max_len" -print_final_stats=1
done
