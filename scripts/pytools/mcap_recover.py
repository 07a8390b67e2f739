#!/usr/bin/env python3
"""How many pose frames the official Python `mcap` reader recovers from (damaged) recordings.

For each file: the distinct log times of messages on `/<name>/pose` topics that the official
reader yields before it gives up, the best of its two ways of reading — the indexed reader
(`make_reader` on a seekable file: summary and chunk index) and the linear stream reader
(`NonSeekingReader`), with CRCs checked (`validate_crcs=True`): quadtwin does not read a chunk
that fails its CRC (which of its bytes are wrong cannot be told), and the official reader with
its checks off would return such a chunk's messages, damaged or not. An exception ends that
way of reading; what it yielded before counts. Install the pinned reader with
scripts/setup-test-tools.sh.

Usage: mcap_recover.py FILE.mcap...   (prints one JSON object: {file: frames})
"""

import json
import sys

from mcap.reader import NonSeekingReader, SeekingReader


def frames(path, make, validate_crcs):
    """Distinct pose log times the reader built by `make` yields before its first error."""
    times = set()
    try:
        with open(path, "rb") as stream:
            reader = make(stream, validate_crcs=validate_crcs)
            for _schema, channel, message in reader.iter_messages():
                if channel.topic.endswith("/pose"):
                    times.add(message.log_time)
    except Exception:  # noqa: BLE001 - any failure ends this way of reading
        pass
    return len(times)


def recover(path):
    return max(
        frames(path, make, validate)
        for make in (SeekingReader, NonSeekingReader)
        for validate in (True,)
    )


def main():
    print(json.dumps({path: recover(path) for path in sys.argv[1:]}))


if __name__ == "__main__":
    main()
