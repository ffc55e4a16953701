"""Independent MuJoCo cross-check of the pinch hold/drop pair
(scenarios/demo-pinch-hold-or-drop-{hold,drop}.toml).

The same planar scene is built in MuJoCo from the TOML values alone (every mass, length,
inertia, radius, torque and friction coefficient is read from the file; only MuJoCo's own
solver settings are chosen here) and simulated for the file's duration_s:

- hold file: the disc's displacement stays below 1 mm over the whole run;
- drop file: the disc has moved more than 10 mm downwards by the end.

Both also check that the tips touch the disc at the start (so neither can pass vacuously)
and that each constant torque presses its tip towards the disc.

Frames. The scenario's world is the x-y plane, y up. MuJoCo's z is up, so world (x, y) maps
to MuJoCo (x, z). The out-of-plane world axis z_w (x_w × y_w) then maps to MuJoCo −y
(x × z = −y), so a counter-clockwise planar angle is a rotation about MuJoCo's −y axis:
- ordinary finger, β = base_angle + q: hinge axis (0, −1, 0), q grows counter-clockwise;
- mirrored finger, β = π − base_angle − q: hinge axis (0, +1, 0);
and a `motor` with gear 1 on that hinge applies the scenario's joint torque with its sign.

Run: python3 -m unittest discover -s tests/python -t tests/python -v
"""

import math
import os
import pathlib
import tomllib
import unittest

try:
    import mujoco
    import numpy as np
except ImportError:  # pragma: no cover - exercised only where mujoco is missing
    mujoco = None

REPO = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
HOLD = SCENARIOS / "demo-pinch-hold-or-drop-hold.toml"
DROP = SCENARIOS / "demo-pinch-hold-or-drop-drop.toml"

# Under CI=true a missing mujoco is a failure, not a skip.
RUN = mujoco is not None or os.environ.get("CI") == "true"

# ---- MuJoCo's own solver settings (the only values not taken from the scenario files) ----------
TIMESTEP_S = 1e-4
# Elliptic friction cone: the exact Coulomb cone |f_t| <= μ f_n (the pyramidal one is an
# approximation of it).
CONE = "elliptic"
# Elliptic, not pyramidal: with the pyramidal cone (noslip or not) the hold file's disc slides
# ~0.5 m in 0.5 s, although it is inside the friction cone.
#
# MuJoCo's contacts are soft: the friction rows are regularised, so a "sticking" contact still
# creeps at a velocity proportional to the friction force it carries. Without noslip (and the
# default impratio = 1) the hold file's disc creeps ~195 mm in 0.5 s. The noslip
# post-processor re-solves the friction rows without that regularisation, so a contact inside
# the cone sticks, as Coulomb's law says (0.08 mm, all of it the first 0.1 s of settling of the
# soft normal contact; impratio = 100 without noslip would also do: 0.10 mm).
#
# The hold margin MuJoCo sees is ~4 %, not 10 %: the friction force acts at the tip's surface,
# ~(r − δ/2) ≈ 9 mm inwards of the link line, so its moment about the joint unloads the normal
# force to f_n = (|τ| − a·M·g/2)/L ≈ 1.024 N instead of |τ|/L = 1.079 N (2·μs·f_n ≈ 1.04·M·g).
# Measured: the hold file's torques scaled by 0.97 still hold, by 0.965 drop (rigid statics with
# that lever arm predicts 0.963), so MuJoCo's hold/drop threshold sits where Coulomb puts it.
NOSLIP_ITERATIONS = 50
SOLVER_ITERATIONS = 200
SOLVER_TOLERANCE = 1e-12
# Contact softness: the default time constant (0.02 s) at 1e-4 s steps, critically damped.
SOLREF = "0.02 1"
# Contact impedance, MuJoCo's default.
SOLIMP = "0.9 0.95 0.001 0.5 2"

HOLD_LIMIT_M = 1e-3
DROP_MIN_M = 10e-3
CONTACT_CHECK_S = 0.01


def load(path):
    with open(path, "rb") as f:
        return tomllib.load(f)


def link_angle(finger, q):
    """The link's direction angle β in the world plane (scenario convention)."""
    if finger.get("mirrored", False):
        return math.pi - finger["base_angle_rad"] - q
    return finger["base_angle_rad"] + q


def build_mjcf(sc):
    """The scene as an MJCF string; every physical value comes from the scenario table `sc`."""
    model = sc["model"]
    g = model["gravity_m_per_s2"]
    obj = model["object"]
    assert obj["kind"] == "disc", obj["kind"]
    fingers = model["fingers"]
    contacts = {c["finger"]: c for c in model["contacts"]}
    ctl = sc["controller"]
    assert ctl["law"] == "constant_torque", ctl["law"]
    assert len(ctl["torques_nm"]) == len(model["fingers"]), "one torque row per finger"
    ox, oy = sc["initial"]["object_position_m"]

    bodies = []
    actuators = []
    pairs = []
    for i, fg in enumerate(fingers):
        assert len(fg["links"]) == 1, "one-link fingers only"
        link = fg["links"][0]
        name = fg["name"]
        bx, by = fg["base_m"]
        # The body frame is not rotated: at q = 0 the link points along β0 in the body frame.
        b0 = link_angle(fg, 0.0)
        dx, dz = math.cos(b0), math.sin(b0)
        L, c = link["length_m"], link["com_m"]
        axis = "0 1 0" if fg.get("mirrored", False) else "0 -1 0"
        inertia = link["inertia_kgm2"]
        # Only the inertia about the hinge (y) axis enters the planar motion; the other two
        # principal moments are set equal to it so the tensor is valid in any orientation.
        bodies.append(f"""
    <body name="{name}" pos="{bx!r} 0 {by!r}">
      <joint name="{name}_q" type="hinge" axis="{axis}" pos="0 0 0" damping="0" armature="0"/>
      <inertial pos="{c * dx!r} 0 {c * dz!r}" mass="{link['mass_kg']!r}"
                diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>
      <geom name="{name}_link" type="capsule" size="0.002"
            fromto="0 0 0 {L * dx!r} 0 {L * dz!r}" contype="0" conaffinity="0" mass="0"/>
      <geom name="{name}_tip" type="sphere" size="{fg['tip_radius_m']!r}"
            pos="{L * dx!r} 0 {L * dz!r}" contype="0" conaffinity="0" mass="0"/>
      <site name="{name}_tip_site" pos="{L * dx!r} 0 {L * dz!r}"/>
    </body>""")
        # The constant torque torques_nm[i] is this motor's ctrl (set in Scene.reset).
        actuators.append(
            f'<motor name="{name}_motor" joint="{name}_q" gear="1" ctrllimited="false"/>'
        )
        ct = contacts[name]
        # MuJoCo has a single friction coefficient per contact: static and kinetic are the same.
        # The static one (friction_coefficient, μs) is used, since it decides hold or drop;
        # kinetic_friction_coefficient has no MuJoCo counterpart.
        mu = ct["friction_coefficient"]
        pairs.append(
            f'<pair geom1="{name}_tip" geom2="disc" condim="3" '
            f'friction="{mu!r} {mu!r} 0 0 0" solref="{SOLREF}" solimp="{SOLIMP}"/>'
        )

    inertia = obj["inertia_kgm2"]
    # The disc: a free planar body (slide x, slide z, hinge about the out-of-plane axis). A sphere
    # of the disc's radius: its section by the plane y = 0, where the tips are, is the disc.
    disc = f"""
    <body name="disc" pos="{ox!r} 0 {oy!r}">
      <joint name="disc_x" type="slide" axis="1 0 0"/>
      <joint name="disc_y" type="slide" axis="0 0 1"/>
      <joint name="disc_th" type="hinge" axis="0 -1 0"/>
      <inertial pos="0 0 0" mass="{obj['mass_kg']!r}"
                diaginertia="{inertia!r} {inertia!r} {inertia!r}"/>
      <geom name="disc" type="sphere" size="{obj['radius_m']!r}" contype="0" conaffinity="0"
            mass="0"/>
    </body>"""

    names = [fg["name"] for fg in fingers]
    return f"""
<mujoco model="pinch">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{TIMESTEP_S!r}" gravity="0 0 {-g!r}" cone="{CONE}" integrator="Euler"
          iterations="{SOLVER_ITERATIONS}" tolerance="{SOLVER_TOLERANCE!r}"
          noslip_iterations="{NOSLIP_ITERATIONS}" noslip_tolerance="1e-12">
    <flag warmstart="enable"/>
  </option>
  <worldbody>{''.join(bodies)}{disc}
  </worldbody>
  <contact>
    <!-- Only the tip-disc pairs collide (every geom has contype = conaffinity = 0). -->
    {' '.join(pairs)}
    <exclude body1="{names[0]}" body2="{names[1]}"/>
  </contact>
  <actuator>
    {' '.join(actuators)}
  </actuator>
</mujoco>
"""


class Scene:
    def __init__(self, path):
        self.sc = load(path)
        self.xml = build_mjcf(self.sc)
        self.m = mujoco.MjModel.from_xml_string(self.xml)
        self.d = mujoco.MjData(self.m)
        self.fingers = self.sc["model"]["fingers"]
        self.torques = [t[0] for t in self.sc["controller"]["torques_nm"]]
        self.qadr = [
            self.m.jnt_qposadr[self.m.joint(f"{fg['name']}_q").id] for fg in self.fingers
        ]
        self.disc_adr = [
            self.m.jnt_qposadr[self.m.joint(n).id] for n in ("disc_x", "disc_y")
        ]
        self.disc_gid = self.m.geom("disc").id
        self.tip_gids = {self.m.geom(f"{fg['name']}_tip").id for fg in self.fingers}
        self.reset()

    def reset(self):
        mujoco.mj_resetData(self.m, self.d)
        for adr, q in zip(self.qadr, self.sc["initial"]["q_rad"]):
            self.d.qpos[adr] = q[0]
        for i, fg in enumerate(self.fingers):
            self.d.ctrl[self.m.actuator(f"{fg['name']}_motor").id] = self.torques[i]
        mujoco.mj_forward(self.m, self.d)

    def disc_xy(self):
        return np.array([self.d.qpos[a] for a in self.disc_adr])

    def tip_disc_contacts(self):
        n = 0
        for k in range(self.d.ncon):
            c = self.d.contact[k]
            if {c.geom1, c.geom2} & self.tip_gids and self.disc_gid in (c.geom1, c.geom2):
                n += 1
        return n

    def tip_pressing_directions(self):
        """For each finger, (tip x − disc x, tip ẍ) from the torque alone (contacts disabled, no
        gravity): a tip presses towards the disc iff the two have opposite signs."""
        m = mujoco.MjModel.from_xml_string(self.xml)
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
        m.opt.gravity[:] = 0.0
        d = mujoco.MjData(m)
        for adr, q in zip(self.qadr, self.sc["initial"]["q_rad"]):
            d.qpos[adr] = q[0]
        d.ctrl[:] = self.d.ctrl
        mujoco.mj_forward(m, d)
        out = {}
        disc_x = d.xpos[m.body("disc").id][0]
        for fg in self.fingers:
            sid = m.site(f"{fg['name']}_tip_site").id
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jacp, None, sid)
            ax = float(jacp[0] @ d.qacc)
            out[fg["name"]] = (float(d.site_xpos[sid][0] - disc_x), ax)
        return out

    def run(self):
        """Simulates duration_s; returns (max |displacement| of the disc over the run, its final
        (x, y) displacement, the number of tip-disc contacts at t = CONTACT_CHECK_S)."""
        self.reset()
        start = self.disc_xy()
        duration = self.sc["timing"]["duration_s"]
        steps = int(round(duration / self.m.opt.timestep))
        check_step = int(round(CONTACT_CHECK_S / self.m.opt.timestep))
        max_disp = 0.0
        contacts_at_check = None
        for k in range(1, steps + 1):
            mujoco.mj_step(self.m, self.d)
            disp = self.disc_xy() - start
            max_disp = max(max_disp, float(np.hypot(*disp)))
            if k == check_step:
                contacts_at_check = self.tip_disc_contacts()
        return max_disp, self.disc_xy() - start, contacts_at_check


@unittest.skipUnless(RUN, "mujoco is not installed (and CI is not 'true')")
class MujocoPinchTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        if mujoco is None:
            raise AssertionError("CI=true but mujoco cannot be imported (pip install mujoco)")
        print(f"\nMuJoCo {mujoco.__version__}")

    def check_common(self, scene):
        dirs = scene.tip_pressing_directions()
        for name, (rel_x, ax) in dirs.items():
            print(f"  {name}: tip x - disc x = {rel_x:+.6f} m, tip x-acceleration from the "
                  f"torque alone = {ax:+.4f} m/s^2 -> "
                  f"{'towards' if rel_x * ax < 0 else 'AWAY FROM'} the disc")
            self.assertLess(rel_x * ax, 0.0, f"{name}'s torque does not press its tip on the disc")
        # The tips start in contact (pressed in by δ), before any step.
        self.assertEqual(scene.tip_disc_contacts(), len(scene.fingers))

    def test_hold(self):
        scene = Scene(HOLD)
        print(f"\n{HOLD.name}:")
        self.check_common(scene)
        max_disp, final, ncon = scene.run()
        print(f"  contacts at t = {CONTACT_CHECK_S} s: {ncon}; disc max |displacement| "
              f"{max_disp * 1e3:.4f} mm, final (x, y) = ({final[0] * 1e3:+.4f}, "
              f"{final[1] * 1e3:+.4f}) mm")
        self.assertGreater(ncon, 0, "no tip-disc contact at t = 0.01 s")
        self.assertLess(max_disp, HOLD_LIMIT_M, "the disc was not held")

    def test_drop(self):
        scene = Scene(DROP)
        print(f"\n{DROP.name}:")
        self.check_common(scene)
        max_disp, final, ncon = scene.run()
        print(f"  contacts at t = {CONTACT_CHECK_S} s: {ncon}; disc max |displacement| "
              f"{max_disp * 1e3:.4f} mm, final (x, y) = ({final[0] * 1e3:+.4f}, "
              f"{final[1] * 1e3:+.4f}) mm")
        self.assertGreater(ncon, 0, "no tip-disc contact at t = 0.01 s")
        self.assertLess(final[1], -DROP_MIN_M, "the disc did not slide down")


if __name__ == "__main__":
    unittest.main()
