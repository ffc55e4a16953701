"""The echoing end of ``handsim bench lockstep``'s raw ping-pong, in Python: what the Zenoh
binding alone costs a Python controller, with no handsim code in the loop.

``handsim bench lockstep --python`` runs it against ``handsim bench ping`` beside the Rust
``handsim bench pong``: blocking, what it adds to a round trip estimates the binding's share of
what the Python client adds to a lockstep step (spinning, two spinning pongers contend for the
cores otherwise than a lockstep does). Same session settings as the client
(``handsim_client.zenoh_config``), same keys and QoS as the Rust pong
(``bridge/bus/src/ping.rs``), same waits as the client's loop: ``block`` waits in the FIFO
channel's ``recv()``, ``spin`` polls ``try_recv()``.
"""

import argparse
import os
import sys
import time

import zenoh

import handsim_client


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--endpoint", required=True, help="the pinger's Zenoh endpoint")
    ap.add_argument("--credentials", help="the bus credentials file [default: the loopback port's]")
    ap.add_argument("--wait", choices=["block", "spin"], default="block")
    ap.add_argument("--low-latency", action="store_true", help="must match the pinger's")
    a = ap.parse_args()
    z = zenoh.open(handsim_client.zenoh_config(a.endpoint, a.low_latency, credentials=a.credentials))
    try:
        pub = z.declare_publisher("handsim-bench/pong", congestion_control=zenoh.CongestionControl.BLOCK,
                                  express=True)
        pings = z.declare_subscriber("handsim-bench/ping")
        recv, try_recv = pings.recv, pings.try_recv
        give_up_s = 20.0
        while True:
            if a.wait == "spin":
                sample, since = try_recv(), time.monotonic()
                while sample is None:
                    os.sched_yield()  # as the client's spin loop: lets Zenoh's threads run
                    if time.monotonic() - since > give_up_s:
                        raise SystemExit(f"pong: no ping for {give_up_s} s")
                    sample = try_recv()
            else:
                sample = recv()
            payload = sample.payload.to_bytes()
            # An empty payload ends the ping-pong.
            if not payload:
                return 0
            pub.put(payload)
    finally:
        z.close()


if __name__ == "__main__":
    sys.exit(main())
