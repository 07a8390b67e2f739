"""Decodes NatNet datagrams with OptiTrack's own Python depacketizer (natnetsdk==4.1.1).

Reads lines "MAJOR.MINOR HEX" from the file named on the command line (or stdin) (one datagram per line, header included) and prints a
JSON list with, per datagram: the message id, the payload length, how many payload bytes the
SDK consumed, the error it raised (if any) and what it decoded, as plain JSON (the SDK's objects
turned into dicts with vars()). Used by ingest/tests/natnet/independent.rs.

Only the SDK's unpacking methods are called (the name-mangled private
NatNetClient.__unpack_mocap_data / __unpack_data_descriptions / __unpack_server_info); no socket
is opened. The SDK prints while it decodes; that goes to /dev/null.
"""

import contextlib
import io
import json
import sys

from natnetsdk.NatNetClient import NatNetClient


def plain(value, depth=0):
    """The SDK's objects as JSON-able values."""
    if depth > 12:
        return None
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if isinstance(value, (bytes, bytearray, memoryview)):
        return bytes(value).decode("utf-8", "replace")
    if isinstance(value, (list, tuple)):
        return [plain(v, depth + 1) for v in value]
    if isinstance(value, dict):
        return {str(k): plain(v, depth + 1) for k, v in value.items()}
    if hasattr(value, "__dict__"):
        return {k: plain(v, depth + 1) for k, v in vars(value).items()}
    return repr(value)


def decode(version, datagram):
    major, minor = (int(x) for x in version.split("."))
    message_id = int.from_bytes(datagram[0:2], "little")
    payload = datagram[4:]
    out = {"id": message_id, "payload_len": len(payload), "consumed": None, "error": None, "decoded": None}
    client = NatNetClient()
    client.set_print_level(0)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            if message_id == NatNetClient.NAT_FRAMEOFDATA:
                consumed, data = client._NatNetClient__unpack_mocap_data(payload, len(payload), major, minor)
                out["consumed"], out["decoded"] = consumed, plain(data)
            elif message_id == NatNetClient.NAT_MODELDEF:
                result = client._NatNetClient__unpack_data_descriptions(payload, len(payload), major, minor)
                if isinstance(result, tuple):
                    out["consumed"], out["decoded"] = result[0], plain(result[1])
                else:  # the SDK returns a bare offset when it meets an unknown type
                    out["consumed"], out["error"] = result, "unknown dataset type"
            elif message_id == NatNetClient.NAT_SERVERINFO:
                consumed = client._NatNetClient__unpack_server_info(payload, len(payload), major, minor)
                out["consumed"] = consumed
                out["decoded"] = {
                    "application_name": client._NatNetClient__application_name,
                    "server_version": list(client._NatNetClient__server_version),
                    "natnet_version": list(client._NatNetClient__nat_net_stream_version_server),
                }
            else:
                out["error"] = "message id not decoded by this tool"
    except Exception as e:  # the SDK has no error type of its own: report what it raised
        out["error"] = f"{type(e).__name__}: {e}"
    return out


def main():
    results = []
    source = open(sys.argv[1]) if len(sys.argv) > 1 else sys.stdin
    for line in source:
        line = line.strip()
        if not line:
            continue
        version, hexdata = line.split()
        results.append(decode(version, bytes.fromhex(hexdata)))
    json.dump(results, sys.stdout)


if __name__ == "__main__":
    main()
