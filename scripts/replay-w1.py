#!/usr/bin/env python3
"""Workload W1 by hand, with release binaries: what `cargo bench -p quadtwin-twin --bench
replay_w1` measures, without the bench build (whose dev-dependency features rebuild `rerun`).

Simulates W1 (4 drones x 240 Hz x 10 min) once if the MCAP is missing, then runs, interleaved
and REPS times each: `quadtwin replay --save` and report-only for every binary given, and
`rerun mcap convert` as the baseline of the same run. Prints per command the wall times, their
median and minimum, the CPU time (user + sys, less sensitive to other jobs on a shared machine)
and the peak RSS (VmHWM sampled from /proc).

Usage: scripts/replay-w1.py [--reps N] [--mcap /tmp/W1.mcap] QUADTWIN_BINARY [MORE_BINARIES...]
e.g.   cargo build --release -p quadtwin-twin && scripts/replay-w1.py target/release/quadtwin
A binary may carry extra `--save` options after commas, measured as a binary of its own:
       scripts/replay-w1.py BEFORE AFTER AFTER,--save-compression,off
"""

import argparse
import os
import pathlib
import shutil
import statistics
import subprocess
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
FLIGHT_S = 600.0


def run(cmd):
    """(wall s, peak RSS MB, CPU s) of one run of `cmd`."""
    started = time.perf_counter()
    child = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak_kb = 0
    while True:
        pid, status, usage = os.wait4(child.pid, os.WNOHANG)
        if pid:
            break
        try:
            with open(f"/proc/{child.pid}/status") as f:
                for line in f:
                    if line.startswith("VmHWM:"):
                        peak_kb = max(peak_kb, int(line.split()[1]))
        except OSError:
            pass
        time.sleep(0.002)
    wall = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{cmd} failed")
    return wall, peak_kb / 1024, usage.ru_utime + usage.ru_stime


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("binaries", nargs="+")
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--mcap", default="/tmp/W1.mcap")
    args = parser.parse_args()
    mcap = args.mcap
    if not os.path.exists(mcap):
        subprocess.run(
            [args.binaries[0].split(",")[0], "sim", str(ROOT / "data/scenarios/paper-circle.toml"), "--out", mcap,
             "--duration-s", "600", "--truth-every", "4"],
            check=True, stdout=subprocess.DEVNULL,
        )
    out = tempfile.mkdtemp()
    commands = {}
    for k, spec in enumerate(args.binaries):
        binary, *save_options = spec.split(",")
        commands[f"[{k}] replay --save"] = [
            binary, "replay", mcap, "--save", f"{out}/{k}.rrd", *save_options]
        commands[f"[{k}] replay"] = [binary, "replay", mcap]
    commands["rerun mcap convert"] = [
        str(ROOT / ".venv/bin/rerun"), "mcap", "convert", mcap, "-o", f"{out}/convert.rrd"]
    results = {name: [] for name in commands}
    for _ in range(args.reps):
        for name, cmd in commands.items():
            results[name].append(run(cmd))
    for k, binary in enumerate(args.binaries):
        print(f"[{k}] = {binary}")
    shutil.rmtree(out)  # the .rrd files (~1 GB for W1)
    for name, runs in results.items():
        walls = [r[0] for r in runs]
        median = statistics.median(walls)
        print(
            f"{name:22s} wall {' '.join(f'{w:.2f}' for w in walls)} s, median {median:.2f} s "
            f"({FLIGHT_S / median:.0f}x real time), min {min(walls):.2f} s; "
            f"CPU median {statistics.median(r[2] for r in runs):.2f} s; "
            f"peak RSS {max(r[1] for r in runs):.0f} MB"
        )


if __name__ == "__main__":
    main()
