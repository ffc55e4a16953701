"""bench/plant_vs_mujoco.py runs and prints its table (a smoke run, not a timing check).

`--quick` builds the plant bench in cargo's test profile, runs it once and times MuJoCo for a
handful of steps: what is checked is that both sides ran (finite, positive ns per step for
handsim's RK4 × 1 and each MuJoCo integrator), that the grasp MuJoCo was timed on held both
contacts (the script fails otherwise), and that the ratio lines are printed.

Run: python3 -m unittest discover -s tests/python -t tests/python -v
"""

import math
import os
import pathlib
import re
import subprocess
import sys
import unittest

try:
    import mujoco
except ImportError:  # pragma: no cover - exercised only where mujoco is missing
    mujoco = None

REPO = pathlib.Path(__file__).resolve().parents[2]
SCRIPT = REPO / "bench" / "plant_vs_mujoco.py"

# Under CI=true a missing mujoco is a failure, not a skip.
RUN = mujoco is not None or os.environ.get("CI") == "true"

ROW = re.compile(r"^(handsim|MuJoCo)\s+(.+?)\s+(\d+)\s+([0-9.]+)×$", re.MULTILINE)


@unittest.skipUnless(RUN, "mujoco is not installed (and CI is not 'true')")
class PlantVsMujocoTest(unittest.TestCase):
    def test_quick_run_prints_the_table(self):
        if mujoco is None:
            raise AssertionError("CI=true but mujoco cannot be imported (pip install mujoco)")
        run = subprocess.run([sys.executable, str(SCRIPT), "--quick"], cwd=REPO,
                             capture_output=True, text=True, timeout=1800)
        print(run.stdout)
        self.assertEqual(run.returncode, 0, f"the script failed:\n{run.stdout}\n{run.stderr}")
        rows = {(sim, integrator.strip()): float(ns) for sim, integrator, ns, _ in
                ROW.findall(run.stdout)}
        self.assertEqual(
            set(rows),
            {("handsim", "RK4 × 1"), ("MuJoCo", "Euler (semi-implicit)"), ("MuJoCo", "RK4"),
             ("MuJoCo", "implicitfast")},
            f"one row per simulator and integrator:\n{run.stdout}")
        for key, ns in rows.items():
            self.assertTrue(math.isfinite(ns) and ns > 0, f"{key}: {ns} ns per step")
        self.assertIn(f"MuJoCo {mujoco.__version__}", run.stdout)
        self.assertRegex(run.stdout, r"handsim RK4×1 / MuJoCo Euler = [0-9.]+× \(target ≤ 2×\)")
        self.assertRegex(run.stdout, r"MuJoCo RK4 / handsim RK4×1 += [0-9.]+× \(target ≥ 5×\)")


if __name__ == "__main__":
    unittest.main()
