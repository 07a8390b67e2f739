#!/usr/bin/env python3
"""The calibration's speed goal by hand, with a release binary: `quadtwin calibrate` of a 40 s,
4-drone flight at 120 and 240 Hz (≤ 10 s on this 2-core machine is the goal), against one
`quadtwin replay` of the same flight as the baseline of the same run (a calibration is some
hundreds of twin runs over the flight, made cheap by keeping the frames in memory).

The flights are simulated once (firmware A, data/firmware/firmware-a.toml, as in tests/e2e/calibrate.rs:
every fitted value off the formation config's), then, interleaved and REPS times each: the replay and the
calibration. Prints per command the wall time median and minimum, the CPU time, the peak RSS,
the twin runs the calibration made and its ratio to the replay.

Usage: scripts/calibrate-bench.py [--reps N] [--jobs N] QUADTWIN_BINARY
e.g.   cargo build --release --workspace && scripts/calibrate-bench.py target/release/quadtwin
"""

import argparse
import json
import pathlib
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from importlib import import_module  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
run = import_module("replay-w1").run

# The fleet of tests/e2e/calibrate.rs: its firmware, and the mocap's latency.
FIRMWARE = (ROOT / "data/firmware/firmware-a.toml").read_text() + "\n[mocap]\nlatency_s = 0.009\n"


def flight(binary, tmp, rate_hz):
    scenario = tmp / "fleet.toml"
    base = ROOT / "data/scenarios/paper-circle.toml"
    scenario.write_text(f'extends = "{base}"\n{FIRMWARE}')
    out = tmp / f"flight-{rate_hz}.mcap"
    subprocess.run(
        [binary, "sim", str(scenario), "--out", str(out), "--duration-s", "40",
         "--mocap-rate-hz", str(rate_hz)],
        check=True, stdout=subprocess.DEVNULL)
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("binary")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    config = ROOT / "data/formation/paper-circle.toml"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        for rate_hz in (120, 240):
            mcap = flight(args.binary, tmp, rate_hz)
            report = tmp / "calib.json"
            commands = {
                "replay (baseline)": [args.binary, "replay", str(mcap), "--config", str(config)],
                "calibrate": [args.binary, "calibrate", str(mcap), "--config", str(config),
                              "--out", str(tmp / "c.toml"), "--report", str(report),
                              "--jobs", str(args.jobs)],
            }
            times = {name: [] for name in commands}
            for _ in range(args.reps):
                for name, cmd in commands.items():
                    times[name].append(run(cmd))
            runs = json.loads(report.read_text())["evaluations"]
            print(f"40 s, 4 drones, {rate_hz} Hz:")
            for name, samples in times.items():
                walls = [w for w, _, _ in samples]
                print(f"  {name:<18} wall median {statistics.median(walls):.2f} s "
                      f"(min {min(walls):.2f} s), CPU {statistics.median(c for _, _, c in samples):.2f} s, "
                      f"RSS {max(r for _, r, _ in samples):.0f} MB")
            ratio = statistics.median(w for w, _, _ in times["calibrate"]) / statistics.median(
                w for w, _, _ in times["replay (baseline)"])
            print(f"  calibrate = {ratio:.0f}× the replay; {runs} twin runs")


if __name__ == "__main__":
    main()
