"""Joint PD in Python, as a handsim controller: tau = -K_p (q - q_d) - K_d qdot, the Rust
``joint_pd`` law (controller/src/baseline.rs) without gravity compensation.

The gains and the target come from a scenario's [controller] table (read with tomllib):
``kp_nm_per_rad``, ``kd_nms_per_rad``, and ``target_q_rad`` (one list per finger), or
``target = "initial"`` (the scenario's [initial] q_rad), or neither: the posture observed at
takeover. This is the controller of ``handsim bench lockstep --python`` on the demo grasp:

    handsim plant scenarios/demo-disc-grasp-hold.toml --port 7447 &
    python3 clients/python/examples/joint_pd.py scenarios/demo-disc-grasp-hold.toml --port 7447
"""

import argparse
import json
import sys
import tomllib

import handsim_client


class JointPd:
    def __init__(self, controller, initial):
        if controller.get("law") != "joint_pd":
            raise ValueError(f"[controller] law is {controller.get('law')!r}, not 'joint_pd'")
        if controller.get("gravity_compensation", False):
            raise ValueError("gravity_compensation needs the model's g(q): not in this example")
        self.kp = float(controller["kp_nm_per_rad"])
        self.kd = float(controller["kd_nms_per_rad"])
        target = controller.get("target", "at_takeover")
        if "target_q_rad" in controller:
            self.configured = [q for finger in controller["target_q_rad"] for q in finger]
        elif target == "initial":
            self.configured = [q for finger in initial["q_rad"] for q in finger]
        elif target == "at_takeover":
            self.configured = None
        else:
            raise ValueError(f"[controller] target {target!r} is not 'initial' or 'at_takeover'")
        self.target = self.configured

    def reset(self):
        self.target = self.configured

    def step(self, obs):
        if self.target is None:
            self.target = list(obs.q_rad)
        kp, kd = self.kp, self.kd
        return [-kp * (q - qd) - kd * v for q, qd, v in zip(obs.q_rad, self.target, obs.qdot_rad_per_s)]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", help="the scenario TOML whose [controller] is a joint_pd")
    ap.add_argument("--port", type=int, default=7447, help="the plant's loopback port (tcp/127.0.0.1:PORT)")
    ap.add_argument("--endpoint", help="a full Zenoh endpoint instead of --port")
    ap.add_argument("--id", default="controller")
    ap.add_argument("--session", default="default")
    ap.add_argument("--credentials", help="the plant's bus credentials file [default: this user's file of the port]")
    ap.add_argument("--wait", choices=["block", "spin"], default="block")
    ap.add_argument("--low-latency", action="store_true", help="Zenoh's low-latency transport (must match the plant's)")
    a = ap.parse_args()
    with open(a.scenario, "rb") as f:
        scenario = tomllib.load(f)
    try:
        law = JointPd(scenario["controller"], scenario.get("initial", {}))
    except (KeyError, ValueError) as e:
        print(f"error: {a.scenario}: {e}", file=sys.stderr)
        return 1
    endpoint = a.endpoint or f"tcp/127.0.0.1:{a.port}"
    summary = handsim_client.run(law, endpoint=endpoint, controller_id=a.id, session=a.session, wait=a.wait,
                                 low_latency=a.low_latency, credentials=a.credentials)
    print(json.dumps(summary.as_dict()))
    return 0 if summary.completed else 1


if __name__ == "__main__":
    raise SystemExit(main())
