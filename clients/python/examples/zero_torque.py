"""The smallest handsim controller: zero torque on every joint.

    handsim plant scenarios/demo-finger-swing.toml --port 7447 &
    python3 clients/python/examples/zero_torque.py --port 7447
"""

import argparse
import json

import handsim_client


def step(obs):
    return [0.0] * obs.joint_count


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, default=7447, help="the plant's loopback port (tcp/127.0.0.1:PORT)")
    ap.add_argument("--endpoint", help="a full Zenoh endpoint instead of --port")
    ap.add_argument("--id", default="controller", help="controller id (liveliness token handsim/<s>/controllers/<id>/<instance>; the plant waits for \"controller\")")
    ap.add_argument("--session", default="default")
    ap.add_argument("--credentials", help="the plant's bus credentials file [default: this user's file of the port, which the plant creates]")
    ap.add_argument("--wait", choices=["block", "spin"], default="block")
    a = ap.parse_args()
    endpoint = a.endpoint or f"tcp/127.0.0.1:{a.port}"
    summary = handsim_client.run(step, endpoint=endpoint, controller_id=a.id, session=a.session, wait=a.wait,
                                 credentials=a.credentials)
    print(json.dumps(summary.as_dict()))
    return 0 if summary.completed else 1


if __name__ == "__main__":
    raise SystemExit(main())
