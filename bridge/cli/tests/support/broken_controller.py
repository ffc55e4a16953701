"""A deliberately broken handsim controller, for bridge/cli/tests/conformance.rs: a joint damper
(tau = -0.05 qdot, id "controller") over Zenoh and MessagePack with the Python client's session
config, description fetch and codecs but none of its checks, and one bug chosen by --bug:

  wrong-k       answers state k with command k + 1
  wrong-length  sends joint_count - 1 torques
  no-token      declares its liveliness token under another instance than its commands carry

    broken_controller.py --bug BUG ENDPOINT SESSION CREDENTIALS

It ignores rejections (that is part of being broken) and exits 0 at run_finished, 1 if nothing
arrives for two minutes.
"""

import argparse
import queue

import zenoh

import handsim_client as hc
from handsim_client.client import fetch_description

ID = "controller"
STATE, EVENT = 0, 1


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bug", choices=["wrong-k", "wrong-length", "no-token"], required=True)
    ap.add_argument("endpoint")
    ap.add_argument("session")
    ap.add_argument("credentials")
    a = ap.parse_args()
    z = zenoh.open(hc.zenoh_config(a.endpoint, credentials=a.credentials))
    try:
        description, _ = fetch_description(z, a.session, 30.0)
        n = description["joint_count"]
        inbox = queue.SimpleQueue()
        subscribers = [
            z.declare_subscriber(hc.keys.state(a.session), lambda s: inbox.put((STATE, s.payload.to_bytes()))),
            z.declare_subscriber(hc.keys.event(a.session), lambda s: inbox.put((EVENT, s.payload.to_bytes()))),
        ]
        publisher = z.declare_publisher(hc.keys.command(a.session), encoding=zenoh.Encoding(hc.ENCODING),
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        instance = str(z.zid())
        token_instance = "someone-else" if a.bug == "no-token" else instance
        token = z.liveliness().declare_token(hc.keys.controller_token(a.session, ID, token_instance))
        while True:
            try:
                kind, payload = inbox.get(timeout=120)
            except queue.Empty:
                return 1
            if kind == EVENT:
                if hc.decode_event(payload)["event"] == "run_finished":
                    token.undeclare()
                    return 0
                continue
            state = hc.decode_state(payload, description)
            if state.instance != description["instance"] or state.active_controller != ID:
                continue
            k = state.k + 1 if a.bug == "wrong-k" else state.k
            torques = [-0.05 * v for v in state.qdot_rad_per_s]
            if a.bug == "wrong-length":
                torques = torques[: n - 1]
            publisher.put(hc.encode_command(k, ID, torques, instance))
    finally:
        z.close()


if __name__ == "__main__":
    raise SystemExit(main())
