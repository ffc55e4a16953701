"""Paper 000's orientation law without angle measurement, in Python, as a handsim controller.

Garcia-Rodriguez & Parra-Vega (2021), eqs. (16)-(20) with the orientation input (17): two
fingers with soft hemispherical tips turn a disc; the object angle is never read, only the joint
angles and velocities and the object centre p (position sensor). The same law as the Rust
``paper000_orientation`` (controller/src/paper000.rs, whose module doc fixes the conventions):

    tau_i = -K_q qdot_i
            - (-1)^i F_di J_i^T [c_i; -s_i]                       (normal part of u_f)
            - r_i (D_i^-1 J_i^T [s_i; c_i] - e_i) lambda_di       (tangential part of u_f)
            - r_i D_i^-1 J_i^T [s_i; c_i] F_beta                  (u_ext)
            - u_theta_i                                           (17)
    F_di      = f_d/2 (1 + cos da)                                 (18)
    lambda_di = -f_d/2 (D_i/r_i) sin da - F_beta                   (19)
    F_beta    = K_bp (beta_bar - beta_d) + K_bv d(beta_bar)/dt,    beta_bar = r_1 a_1 - r_2 a_2 + pi   (20)
    u_theta_i = (-1)^(i+1) beta_theta dtheta_bar / D_L J_i^T [y_1 - y_2; x_2 - x_1]                 (17)
    theta_hat = atan((y_1 - y_2)/(x_2 - x_1)),  dtheta_bar = theta_hat - theta_d,  D_L = |O_2 - O_1|^2

with alpha_i = atan(-(y - y_i)/(x - x_i)) (eq. 1), c_i = cos alpha_i, s_i = sin alpha_i,
D_i = |p - O_i|, O_i the tip centres, J_i = dO_i/dq_i from the controller's own kinematic model.
Conventions (plant frame x right, y up): model finger 0 is the paper's i = 1 (left, (-1)^i = -1),
finger 1 is i = 2 (right, +1); e_i = (-1)^i s_hand (1, ..., 1) (all ones for the paper's hand:
left mirrored, right ordinary). theta_d is clockwise (the paper's convention).
grasp_target = "collinear" (default): da = a_1 - a_2, beta_d = pi; "printed": da = a_1 - a_2 + theta_d,
beta_d = pi - theta_d. d(beta_bar)/dt is computed from the exact tip velocities J_i qdot_i and the
object velocity estimated by a backward difference of p (zero on the first step after a reset).

The model (finger bases, mirroring, link lengths, tip radii, disc radius, contact stiffness) and
the gains come from a scenario TOML (its [controller_model] or else [model] table, and its
[controller] table), read with tomllib:

    handsim plant scenarios/paper000-fig08-09-orientation.toml --port 7447 &
    python3 clients/python/examples/paper000_orientation.py \\
        scenarios/paper000-fig08-09-orientation.toml --port 7447
"""

import argparse
import json
import math
import sys

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib  # type: ignore

import handsim_client

PI = math.pi

DEFAULT_GAINS = {
    "f_d_n": 2.5,
    "k_q_nms_per_rad": 0.05,
    "k_beta_p_n_per_m": 20.0,
    "k_beta_v_ns_per_m": 8.0,
    "theta_d_rad": 0.0,
    "grasp_target": "collinear",
    "beta_theta_nm_per_rad": 0.5,
}


class Finger:
    """A planar serial chain: link j points along beta_j = beta_b + s (q_1 + ... + q_j)."""

    def __init__(self, spec):
        self.name = spec["name"]
        self.base = (float(spec["base_m"][0]), float(spec["base_m"][1]))
        base_angle = float(spec.get("base_angle_rad", 0.0))
        mirrored = bool(spec.get("mirrored", False))
        self.base_link_angle = PI - base_angle if mirrored else base_angle
        self.sign = -1.0 if mirrored else 1.0
        self.tip_radius = float(spec["tip_radius_m"])
        self.lengths = [float(link["length_m"]) for link in spec["links"]]

    @property
    def dof(self):
        return len(self.lengths)

    def kinematics(self, q, qd):
        """Tip centre O, its velocity O_dot, and the Jacobian columns dO/dq_m = s (O - p_m)^perp."""
        s = self.sign
        angle = self.base_link_angle
        rate = 0.0
        x, y = self.base
        vx = vy = 0.0
        joints = []
        for length, qj, qdj in zip(self.lengths, q, qd):
            angle += s * qj
            rate += s * qdj
            joints.append((x, y))
            ca, sa = math.cos(angle), math.sin(angle)
            x += length * ca
            y += length * sa
            vx -= length * rate * sa
            vy += length * rate * ca
        cols = [(-s * (y - jy), s * (x - jx)) for jx, jy in joints]
        return (x, y), (vx, vy), cols


class Paper000Orientation:
    """Eqs. (16)-(20) + (17). ``step(obs) -> torques``, ``reset()`` on takeover, ``signals()``."""

    def __init__(self, scenario, controller_id="controller"):
        # The controller's model knowledge: [controller_model] when the scenario has one
        # (deliberate model mismatch), else the plant's [model].
        model = scenario.get("controller_model", scenario["model"])
        fingers = model["fingers"]
        if len(fingers) != 2:
            raise ValueError(f"paper 000 needs exactly two fingers (left = i = 1, right = i = 2), not {len(fingers)}")
        obj = model.get("object", {})
        if obj.get("kind") != "disc":
            raise ValueError("paper 000 needs a disc object (model.object.kind = \"disc\")")
        if float(model.get("gravity_m_per_s2", 0.0)) != 0.0:
            print("warning: eq. (16) has no gravity compensation (paper 000 uses it with g = 0)", file=sys.stderr)
        self.fingers = [Finger(f) for f in fingers]
        self.object_radius = float(obj["radius_m"])
        # Soft-contact stiffness k of each finger, for the force estimate k*delta^2 (a signal only).
        self.stiffness = [None, None]
        names = [f.name for f in self.fingers]
        for c in model.get("contacts", []):
            if c.get("model") == "soft" and c.get("finger") in names:
                self.stiffness[names.index(c["finger"])] = float(c["stiffness_n_per_m2"])
        self.offsets = [0, self.fingers[0].dof]
        self.joint_count = self.fingers[0].dof + self.fingers[1].dof
        # Gains: the scenario's controller named by the id, as `handsim controller` reads them
        # ("controller" is the [controller] table, others are [controllers.<id>]), else [controller].
        table = scenario.get("controllers", {}).get(controller_id) if controller_id != "controller" else None
        table = table if table is not None else scenario.get("controller", {})
        if table.get("law", "paper000_orientation") != "paper000_orientation":
            print(f"note: the scenario's law for {controller_id!r} is {table['law']!r}; running "
                  "paper000_orientation with its gains", file=sys.stderr)
        g = dict(DEFAULT_GAINS)
        for key, value in table.items():
            if key in g:
                g[key] = value
        self.f_d = float(g["f_d_n"])
        self.k_q = float(g["k_q_nms_per_rad"])
        self.k_bp = float(g["k_beta_p_n_per_m"])
        self.k_bv = float(g["k_beta_v_ns_per_m"])
        self.theta_d = float(g["theta_d_rad"])
        self.beta_theta = float(g["beta_theta_nm_per_rad"])
        if g["grasp_target"] == "collinear":
            offset = 0.0
        elif g["grasp_target"] == "printed":
            offset = self.theta_d
        else:
            raise ValueError(f"grasp_target must be \"collinear\" or \"printed\", not {g['grasp_target']!r}")
        self.delta_alpha_offset = offset
        self.beta_d = PI - offset
        if self.f_d <= 0 or min(self.k_q, self.k_bp, self.k_bv, self.beta_theta) < 0:
            raise ValueError(f"invalid gains {g}")
        # e_i = (-1)^i s_hand: left (i = 1) -s, right (i = 2) +s.
        self.e_sign = [-self.fingers[0].sign, self.fingers[1].sign]
        self._signals = {}
        self.reset()

    def reset(self):
        self.previous = None  # (time_ns, p)
        self.velocity = (0.0, 0.0)

    def _object_velocity(self, time_ns, p):
        if self.previous is not None:
            t0, p0 = self.previous
            if time_ns > t0:
                dt = (time_ns - t0) * 1e-9
                self.velocity = ((p[0] - p0[0]) / dt, (p[1] - p0[1]) / dt)
        self.previous = (time_ns, p)
        return self.velocity

    def step(self, obs):
        if obs.object_position_m is None:
            raise RuntimeError("paper000_orientation needs the object position sensor ([sensors] object_position = true)")
        if len(obs.q_rad) != self.joint_count:
            raise RuntimeError(f"the plant has {len(obs.q_rad)} joints, the scenario model {self.joint_count}")
        px, py = obs.object_position_m
        pdx, pdy = self._object_velocity(obs.time_ns, (px, py))
        q, qd = obs.q_rad, obs.qdot_rad_per_s
        kin = []
        for f, o in zip(self.fingers, self.offsets):
            kin.append(f.kinematics(q[o:o + f.dof], qd[o:o + f.dof]))
        (o1, o2) = (kin[0][0], kin[1][0])

        alpha, alpha_rate, d = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
        for i in range(2):
            (ox, oy), (ovx, ovy), _ = kin[i]
            dx, dy = px - ox, py - oy
            alpha[i] = math.atan(-dy / dx)
            d[i] = math.sqrt(dx * dx + dy * dy)
            relx, rely = pdx - ovx, pdy - ovy
            alpha_rate[i] = (dy * relx - dx * rely) / (d[i] * d[i])
        c = [math.cos(a) for a in alpha]
        s = [math.sin(a) for a in alpha]
        r = [self.fingers[0].tip_radius, self.fingers[1].tip_radius]

        delta_alpha = alpha[0] - alpha[1] + self.delta_alpha_offset
        beta_bar = r[0] * alpha[0] - r[1] * alpha[1] + PI
        beta_bar_rate = r[0] * alpha_rate[0] - r[1] * alpha_rate[1]
        f_beta = self.k_bp * (beta_bar - self.beta_d) + self.k_bv * beta_bar_rate
        f_d = [self.f_d / 2.0 * (1.0 + math.cos(delta_alpha))] * 2
        lambda_d = [-self.f_d / 2.0 * (d[i] / r[i]) * math.sin(delta_alpha) - f_beta for i in range(2)]

        theta_hat = math.atan2(o1[1] - o2[1], o2[0] - o1[0])
        delta_theta_bar = theta_hat - self.theta_d
        dlx, dly = o2[0] - o1[0], o1[1] - o2[1]
        d_l = dlx * dlx + dly * dly
        grad = (o1[1] - o2[1], o2[0] - o1[0])

        tau = [0.0] * self.joint_count
        for i, (f, o) in enumerate(zip(self.fingers, self.offsets)):
            sign_i = -1.0 if i == 0 else 1.0  # (-1)^i, paper i = 1, 2
            e = self.e_sign[i]
            for m, (cx, cy) in enumerate(kin[i][2]):
                j = o + m
                jt_normal = cx * c[i] - cy * s[i]
                jt_tangent = cx * s[i] + cy * c[i]
                rolling = r[i] * (jt_tangent / d[i] - e)
                t = (-self.k_q * qd[j]
                     - sign_i * f_d[i] * jt_normal
                     - rolling * lambda_d[i]
                     - r[i] / d[i] * jt_tangent * f_beta)
                # - u_theta_i, u_theta_i = (-1)^(i+1) beta_theta dtheta_bar / D_L J_i^T grad
                t -= -sign_i * self.beta_theta * delta_theta_bar / d_l * (cx * grad[0] + cy * grad[1])
                tau[j] = t
        self._signals = {
            "alpha_left_rad": alpha[0],
            "alpha_right_rad": alpha[1],
            "d_left_m": d[0],
            "d_right_m": d[1],
            "f_d_left_n": f_d[0],
            "f_d_right_n": f_d[1],
            "lambda_d_left_n": lambda_d[0],
            "lambda_d_right_n": lambda_d[1],
        }
        for i, side in enumerate(("left", "right")):
            k = self.stiffness[i]
            if k is not None:
                delta = r[i] + self.object_radius - d[i]
                f_est = k * delta * delta if delta > 0.0 else 0.0
                self._signals[f"f_est_{side}_n"] = f_est
                self._signals[f"delta_f_est_{side}_n"] = f_est - f_d[i]
        self._signals.update({
            "delta_alpha_rad": delta_alpha,
            "beta_bar": beta_bar,
            "delta_beta_bar_m": beta_bar - self.beta_d,
            "beta_bar_rate_m_per_s": beta_bar_rate,
            "f_beta_n": f_beta,
            "theta_hat_rad": theta_hat,
            "delta_theta_bar_rad": delta_theta_bar,
            "d_l_m2": d_l,
            "object_velocity_est_x_m_per_s": pdx,
            "object_velocity_est_y_m_per_s": pdy,
        })
        return tau

    def signals(self):
        """The law's values at the last step (the Rust law's signal names), sent with each command."""
        return self._signals


def load_scenario(path):
    with open(path, "rb") as f:
        return tomllib.load(f)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", help="scenario TOML (its [model] and [controller] tables)")
    ap.add_argument("--port", type=int, default=7447, help="the plant's loopback port (tcp/127.0.0.1:PORT)")
    ap.add_argument("--endpoint", help="a full Zenoh endpoint instead of --port")
    ap.add_argument("--id", default="controller",
                    help="controller id (the plant waits for \"controller\"; with another id the gains "
                         "come from [controllers.<id>] when the scenario has it)")
    ap.add_argument("--session", default="default")
    ap.add_argument("--zenoh-config", help="a Zenoh JSON5 config file used verbatim")
    ap.add_argument("--credentials", help="the plant's bus credentials file [default: this user's file of the port, which the plant creates]")
    ap.add_argument("--start-timeout-s", type=float, default=30.0)
    ap.add_argument("--idle-timeout-s", type=float, default=None,
                    help="give up when no state arrives for this long (default: wait for ever)")
    a = ap.parse_args(argv)
    law = Paper000Orientation(load_scenario(a.scenario), a.id)
    summary = handsim_client.run(
        law,
        endpoint=a.endpoint or f"tcp/127.0.0.1:{a.port}",
        controller_id=a.id,
        session=a.session,
        joint_count=law.joint_count,
        start_timeout_s=a.start_timeout_s,
        idle_timeout_s=a.idle_timeout_s,
        zenoh_config_file=a.zenoh_config,
        credentials=a.credentials,
    )
    out = summary.as_dict()
    out["last_signals"] = law.signals()
    print(json.dumps(out))
    return 0 if summary.completed else 1


if __name__ == "__main__":
    raise SystemExit(main())
