"""A controller for the 3-D plant (paper 002's fingers and sphere): joint damping,
tau = -d * qdot on every joint, which can only remove energy. It also checks that the state
carries the sphere's pose (``obs.object_3d``), as a 3-D law would use it.

    handsim plant scenarios/demo-spatial-free-fall-lossless.toml --port 7447 &
    python3 clients/python/examples/spatial_joint_damping.py --port 7447 --damping 0.02

With ``--damping 0`` it sends exactly zero torques: the run is then the scenario's own
(Rust) zero law, bit for bit.
"""

import argparse
import json
import math

import handsim_client


class JointDamping:
    def __init__(self, damping_nms_per_rad):
        if not (math.isfinite(damping_nms_per_rad) and damping_nms_per_rad >= 0.0):
            raise ValueError(f"--damping {damping_nms_per_rad}: must be finite and >= 0")
        self.damping = damping_nms_per_rad
        self.largest_quaternion_error = 0.0

    def step(self, obs):
        o = obs.object_3d
        if o is None or o["orientation_wxyz"] is None:
            raise handsim_client.ProtocolError(f"state {obs.k} carries no 3-D object pose: is the plant 3-D?")
        norm = math.sqrt(sum(c * c for c in o["orientation_wxyz"]))
        self.largest_quaternion_error = max(self.largest_quaternion_error, abs(norm - 1.0))
        # `-0.0 * v` would be -0.0 for v > 0: send exact zeros when undamped.
        if self.damping == 0.0:
            return [0.0] * obs.joint_count
        return [-self.damping * v for v in obs.qdot_rad_per_s]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, default=7447, help="the plant's loopback port (tcp/127.0.0.1:PORT)")
    ap.add_argument("--endpoint", help="a full Zenoh endpoint instead of --port")
    ap.add_argument("--id", default="controller", help="controller id (the plant waits for \"controller\")")
    ap.add_argument("--session", default="default")
    ap.add_argument("--credentials", help="the plant's bus credentials file [default: this user's file of the port, which the plant creates]")
    ap.add_argument("--damping", type=float, default=0.02, help="joint damping d [N·m·s/rad]")
    ap.add_argument("--start-timeout-s", type=float, default=30.0)
    ap.add_argument("--idle-timeout-s", type=float, default=None)
    a = ap.parse_args()
    law = JointDamping(a.damping)
    endpoint = a.endpoint or f"tcp/127.0.0.1:{a.port}"
    summary = handsim_client.run(law, endpoint=endpoint, controller_id=a.id, session=a.session, space="spatial",
                                 start_timeout_s=a.start_timeout_s, idle_timeout_s=a.idle_timeout_s,
                                 credentials=a.credentials)
    report = summary.as_dict()
    report["largest_quaternion_norm_error"] = law.largest_quaternion_error
    print(json.dumps(report))
    return 0 if summary.completed else 1


if __name__ == "__main__":
    raise SystemExit(main())
