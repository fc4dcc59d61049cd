#!/usr/bin/env python3
"""Conformance probe: read our RTDE server with a client we did not write.

Connects ur_rtde's RTDEReceiveInterface (PyPI package `ur-rtde`; it always uses port
30004) to HOST and records (timestamp, actual_q, actual_qd) samples until --seconds have
passed or the server goes away, then writes them as JSON. Used by
tests/tests/rtde_conformance.rs, which compares them with the plant's own trace.

Every getter of RTDEReceiveInterface locks the receive thread's state separately, so a
sample is kept only when two reads around it agree (same timestamp, same actual_q): the
values then come from one data package.
"""

import argparse
import json
import struct
import sys
import time


def bits(x: float) -> int:
    """IEEE-754 bits of a double: JSON readers need not parse decimals to the last bit."""
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("host")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", required=True)
    ap.add_argument("--variables", default="default",
                    help="'default' (ur_rtde's full default recipe) or a comma-separated list")
    ap.add_argument("--frequency", type=float, default=-1.0,
                    help="-1: ur_rtde picks 500 Hz for e-Series, 125 Hz for CB3")
    args = ap.parse_args()

    import rtde_receive  # from the ur-rtde package
    try:
        from importlib.metadata import version
        ur_rtde_version = version("ur_rtde")
    except Exception:  # pragma: no cover - metadata missing
        ur_rtde_version = "unknown"

    if args.variables == "default":
        r = rtde_receive.RTDEReceiveInterface(args.host, args.frequency)
    else:
        names = [v for v in args.variables.split(",") if v]
        r = rtde_receive.RTDEReceiveInterface(args.host, args.frequency, names)
    print(f"connected ur_rtde {ur_rtde_version}", flush=True)

    samples = []
    last_ts = None
    last_change = time.monotonic()
    end = time.monotonic() + args.seconds
    disconnected = False
    while time.monotonic() < end:
        if not r.isConnected():
            disconnected = True
            break
        try:
            ts1 = r.getTimestamp()
            q1 = list(r.getActualQ())
            qd = list(r.getActualQd())
            ts2 = r.getTimestamp()
            q2 = list(r.getActualQ())
        except RuntimeError:
            disconnected = True
            break
        now = time.monotonic()
        if ts1 == ts2 and q1 == q2 and ts1 != last_ts:
            samples.append({"timestamp": ts1, "actual_q": q1, "actual_qd": qd,
                            "bits": {"timestamp": bits(ts1), "actual_q": [bits(x) for x in q1],
                                     "actual_qd": [bits(x) for x in qd]}})
            last_ts = ts1
            last_change = now
        elif now - last_change > 1.0:
            # Nothing new for a second: the server stopped sending.
            disconnected = True
            break
        time.sleep(0.0002)
    try:
        r.disconnect()
    except Exception:
        pass
    with open(args.out, "w") as f:
        json.dump({"ur_rtde": ur_rtde_version, "host": args.host, "samples": samples,
                   "disconnected": disconnected}, f)
    try:
        print(f"{len(samples)} samples", flush=True)
    except BrokenPipeError:
        pass
    return 0 if samples else 1


if __name__ == "__main__":
    sys.exit(main())
