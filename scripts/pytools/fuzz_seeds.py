#!/usr/bin/env python3
"""Seeds for the MCAP fuzz targets (ingest/fuzz) out of MCAP files written by official writers.

For `mcap_read` each file is copied as it is (whole-file seeds). For `pose_decode` the data of
the first MESSAGES messages of every channel is written as one seed each (per-message seeds:
CDR, protobuf and JSON payloads of every schema the files hold). Files are read with the
official `mcap` reader.

Usage: fuzz_seeds.py OUT_DIR FILE.mcap...   (needs scripts/setup-test-tools.sh)
Writes OUT_DIR/mcap_read/NAME.mcap and OUT_DIR/pose_decode/NAME-CHANNEL-K.bin; prints counts.
"""

import re
import shutil
import sys
from pathlib import Path

from mcap.reader import make_reader

MESSAGES = 2


def main():
    out = Path(sys.argv[1])
    files = [Path(f) for f in sys.argv[2:]]
    (out / "mcap_read").mkdir(parents=True, exist_ok=True)
    (out / "pose_decode").mkdir(parents=True, exist_ok=True)
    payloads = 0
    for f in files:
        shutil.copyfile(f, out / "mcap_read" / f.name)
        seen = {}
        with open(f, "rb") as stream:
            for schema, channel, message in make_reader(stream).iter_messages():
                k = seen.get(channel.id, 0)
                if k >= MESSAGES:
                    continue
                seen[channel.id] = k + 1
                name = schema.name if schema else "none"
                slug = re.sub(r"[^A-Za-z0-9]+", "_", f"{f.stem}-{name}-{channel.message_encoding}")
                (out / "pose_decode" / f"{slug}-{k}.bin").write_bytes(message.data)
                payloads += 1
    print(f"{len(files)} files, {payloads} message payloads")


if __name__ == "__main__":
    main()
