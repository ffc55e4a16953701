"""The Python paper 000 orientation law gives the Rust law's torques, bit for bit (offline).

The fixture holds 40 consecutive states of `handsim sim scenarios/paper000-fig08-09-orientation.toml`
and the torques the Rust `paper000_orientation` computed for them (the velocity estimate of the
law depends on the previous state, so the states are fed in order).
"""

import json
import math
import os
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
sys.path.insert(0, os.path.join(HERE, "..", "examples"))

from paper000_orientation import Paper000Orientation, load_scenario  # noqa: E402

from handsim_client import Observation  # noqa: E402


class Paper000OrientationLaw(unittest.TestCase):
    def setUp(self):
        with open(os.path.join(HERE, "fixtures", "paper000_orientation_rust.json"), encoding="utf-8") as f:
            self.fixture = json.load(f)
        self.law = Paper000Orientation(load_scenario(os.path.join(REPO, self.fixture["scenario"])))

    def feed(self):
        for s in self.fixture["steps"]:
            obs = Observation(s["k"], s["time_ns"], "py", s["q_rad"], s["qdot_rad_per_s"], s["object_position_m"])
            yield s, self.law.step(obs)

    def test_torques_equal_the_rust_law(self):
        for s, tau in self.feed():
            self.assertEqual(tau, s["torques_nm"], f"k = {s['k']}")
            sig = self.law.signals()
            self.assertEqual(sig["f_beta_n"], s["f_beta_n"])
            self.assertEqual(sig["delta_theta_bar_rad"], s["delta_theta_bar_rad"])

    def test_reset_restarts_the_velocity_estimate(self):
        steps = list(self.feed())
        self.law.reset()
        s = self.fixture["steps"][0]
        tau = self.law.step(Observation(0, 0, "py", s["q_rad"], s["qdot_rad_per_s"], s["object_position_m"]))
        self.assertEqual(tau, steps[0][1])

    def test_needs_the_position_sensor(self):
        s = self.fixture["steps"][0]
        with self.assertRaisesRegex(RuntimeError, "object position sensor"):
            self.law.step(Observation(0, 0, "py", s["q_rad"], s["qdot_rad_per_s"], None))

    def test_model_and_gains_come_from_the_scenario(self):
        self.assertEqual(self.law.joint_count, 8)
        self.assertEqual([f.sign for f in self.law.fingers], [-1.0, 1.0])
        self.assertEqual(self.law.fingers[1].base, (0.1523, 0.0))
        self.assertEqual(self.law.beta_theta, 0.5)
        self.assertTrue(math.isclose(self.law.beta_d, math.pi))


if __name__ == "__main__":
    unittest.main()
