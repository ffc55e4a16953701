"""End to end: the Rust plant (`handsim plant`) runs paper 000 scenarios against the Python
example controller, over Zenoh on a free loopback port, and meets the scenarios' expectations.

Opt-in: set `HANDSIM_BIN` to a `handsim` binary built from this checkout (a stale binary from
a build cache would test the wrong plant), e.g.

    cargo build -p handsim --locked
    HANDSIM_BIN="${CARGO_TARGET_DIR:-target}/debug/handsim" \
        python3 -m unittest discover -s clients/python/tests -t clients/python -p 'test_end_to_end.py' -v

Skipped (with the reason) without it, except under `CI=true`, where a missing binary is a
failure: CI must not pass what it did not run. Every process has a bounded timeout and is
killed on failure; ports are free loopback ports.
"""

import json
import os
import socket
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
CLIENT = os.path.abspath(os.path.join(HERE, ".."))
REPO = os.path.abspath(os.path.join(CLIENT, "..", ".."))
EXAMPLE = os.path.join(CLIENT, "examples", "paper000_orientation.py")
TIMEOUT_S = 300  # a debug-build plant runs the 30 000-step scenario in ~15 s


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def find_handsim():
    c = os.environ.get("HANDSIM_BIN")
    if not c:
        why = "set HANDSIM_BIN to a handsim binary of this checkout to run the end-to-end tests"
        if os.environ.get("CI") == "true":
            raise RuntimeError(f"CI=true: {why}")
        return None, why
    c = os.path.abspath(c)
    try:
        r = subprocess.run([c, "plant", "--help"], capture_output=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise RuntimeError(f"HANDSIM_BIN={c}: {e}") from None
    if r.returncode != 0:
        raise RuntimeError(f"HANDSIM_BIN={c} has no working `plant` command: {r.stderr.decode(errors='replace')}")
    return c, None


HANDSIM, WHY_NOT = find_handsim()


def python_env():
    env = dict(os.environ)
    # The package from this checkout, installed or not.
    env["PYTHONPATH"] = CLIENT + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


class Processes:
    """Starts processes, and kills whatever is still running at the end."""

    def __init__(self):
        self.procs = []

    def start(self, args, **kw):
        p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, **kw)
        self.procs.append(p)
        return p

    def finish(self, p):
        try:
            out, err = p.communicate(timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            p.kill()
            out, err = p.communicate()
            raise AssertionError(f"{p.args[:3]} did not finish within {TIMEOUT_S} s\n{out}\n{err}")
        return p.returncode, out, err

    def close(self):
        for p in self.procs:
            if p.poll() is None:
                p.kill()
                p.communicate()


@unittest.skipIf(HANDSIM is None, WHY_NOT)
class RustPlantPythonController(unittest.TestCase):
    def setUp(self):
        self.procs = Processes()
        self.tmp = tempfile.TemporaryDirectory(prefix="handsim-py-e2e-")

    def tearDown(self):
        self.procs.close()
        self.tmp.cleanup()

    def credentials(self, port):
        """The bus credentials file of the plant on ``port``: the plant creates it, every
        controller is handed its path."""
        return os.path.join(self.tmp.name, f"bus-{port}.toml")

    def plant(self, scenario, port, out):
        return self.procs.start([HANDSIM, "plant", scenario, "--port", str(port), "--out", out, "--quiet",
                                 "--start-timeout-s", "60", "--on-fault", "abort",
                                 "--credentials", self.credentials(port)])

    def python(self, scenario, port, cid):
        return self.procs.start([sys.executable, EXAMPLE, scenario, "--port", str(port), "--id", cid,
                                 "--credentials", self.credentials(port),
                                 "--start-timeout-s", "60", "--idle-timeout-s", "60"], env=python_env())

    def check_python(self, p):
        code, out, err = self.procs.finish(p)
        self.assertEqual(code, 0, f"python controller failed:\n{out}\n{err}")
        return json.loads(out.strip().splitlines()[-1])

    def check_plant(self, p, out_dir):
        code, out, err = self.procs.finish(p)
        self.assertEqual(code, 0, f"plant failed (exit {code}):\n{out}\n{err}")
        with open(os.path.join(out_dir, "summary.json"), encoding="utf-8") as f:
            return json.load(f)

    def sim(self, scenario, out_dir):
        code, out, err = self.procs.finish(self.procs.start([HANDSIM, "sim", scenario, "--out", out_dir, "--quiet"]))
        self.assertEqual(code, 0, f"handsim sim failed:\n{out}\n{err}")

    def test_orientation_scenario_passes_and_equals_the_in_process_run(self):
        scenario = "scenarios/paper000-fig08-09-orientation-paper-rolling.toml"
        port = free_port()
        out = os.path.join(self.tmp.name, "bus")
        plant = self.plant(scenario, port, out)
        py = self.python(scenario, port, "controller")
        s = self.check_python(py)
        summary = self.check_plant(plant, out)
        self.assertEqual(s["finished"], {"kind": "completed"})
        self.assertEqual((s["answered"], s["takeovers"], s["first_k"]), (summary["steps"] + 1, 1, 0))
        self.assertTrue(summary["passed"])
        lockstep = summary["lockstep"]
        self.assertEqual(lockstep["rejected"], {})
        self.assertEqual(lockstep["deadline_misses"], 0)
        print(f"\n  python controller: {lockstep['steps_per_s']:.0f} steps/s, round trip p50 "
              f"{lockstep['round_trip_us']['p50_us']:.0f} us ({os.path.basename(HANDSIM)} {HANDSIM.split(os.sep)[-2]})",
              file=sys.stderr)
        # The Python law is the Rust law to the last bit: the co-simulated trajectory (controller
        # signals included) equals the in-process `handsim sim` run.
        ref = os.path.join(self.tmp.name, "sim")
        self.sim(scenario, ref)
        with open(os.path.join(out, "trajectory.csv"), "rb") as a, open(os.path.join(ref, "trajectory.csv"), "rb") as b:
            self.assertTrue(a.read() == b.read(), "co-simulated trajectory differs from handsim sim")

    def test_a_spinning_python_controller_answers_every_state_of_a_spinning_plant(self):
        # The demo grasp with the joint PD example, both ends polling (`--wait spin`): the loop
        # that yields the core between polls answers every state, once, and the run passes.
        scenario = "scenarios/demo-disc-grasp-hold.toml"
        port = free_port()
        out = os.path.join(self.tmp.name, "spin")
        plant = self.procs.start([HANDSIM, "plant", scenario, "--port", str(port), "--out", out, "--quiet",
                                  "--start-timeout-s", "60", "--on-fault", "abort", "--wait", "spin",
                                  "--credentials", self.credentials(port)])
        py = self.procs.start([sys.executable, os.path.join(CLIENT, "examples", "joint_pd.py"), scenario,
                               "--port", str(port), "--credentials", self.credentials(port), "--wait", "spin"],
                              env=python_env())
        s = self.check_python(py)
        summary = self.check_plant(plant, out)
        self.assertEqual(s["finished"], {"kind": "completed"})
        self.assertEqual((s["answered"], s["takeovers"], s["first_k"]), (summary["steps"] + 1, 1, 0))
        self.assertTrue(summary["passed"])
        self.assertEqual(summary["lockstep"]["rejected"], {})

    def test_swap_from_a_rust_controller_to_a_python_one(self):
        scenario = "scenarios/paper000-swap-grasping-to-orientation.toml"
        port = free_port()
        out = os.path.join(self.tmp.name, "swap")
        plant = self.plant(scenario, port, out)
        rust = self.procs.start([HANDSIM, "controller", "--scenario", scenario, "--id", "controller",
                                 "--port", str(port), "--credentials", self.credentials(port)])
        py = self.python(scenario, port, "orientation")
        s = self.check_python(py)
        summary = self.check_plant(plant, out)
        code, rout, rerr = self.procs.finish(rust)
        self.assertEqual(code, 0, f"rust controller failed:\n{rout}\n{rerr}")
        self.assertTrue(summary["passed"])
        # At t = 5 s (k = 10 000, period 0.5 ms) the Python controller takes over, once, and answers
        # every step to the end.
        self.assertEqual((s["takeovers"], s["first_k"], s["last_k"]), (1, 10000, summary["steps"]))
        self.assertEqual(s["standby_states"], 10000)
        events = summary["lockstep"]["bus_events"]
        self.assertIn({"event": "controller_activated", "controller_id": "orientation", "k": 10000}, events)
        self.assertEqual(summary["lockstep"]["rejected"], {})
        ref = os.path.join(self.tmp.name, "sim")
        self.sim(scenario, ref)
        with open(os.path.join(out, "trajectory.csv"), "rb") as a, open(os.path.join(ref, "trajectory.csv"), "rb") as b:
            self.assertTrue(a.read() == b.read(), "co-simulated trajectory differs from handsim sim")

    def test_a_python_controller_with_wrong_credentials_is_refused(self):
        scenario = "scenarios/paper000-fig08-09-orientation-paper-rolling.toml"
        port = free_port()
        plant = self.plant(scenario, port, os.path.join(self.tmp.name, "refused"))
        wrong = os.path.join(self.tmp.name, "wrong.toml")
        with open(os.open(wrong, os.O_WRONLY | os.O_CREAT, 0o600), "w", encoding="utf-8") as f:
            f.write('user = "handsim-guess"\npassword = "guess"\n')
        py = self.procs.start([sys.executable, EXAMPLE, scenario, "--port", str(port), "--credentials", wrong,
                               "--start-timeout-s", "5"], env=python_env())
        code, out, err = self.procs.finish(py)
        self.assertNotEqual(code, 0, f"a controller with wrong credentials ran:\n{out}")
        self.assertIn("cannot open a Zenoh session", err)
        # The plant is still waiting for its controller, untouched.
        self.assertIsNone(plant.poll())

    def spatial_python(self, port, damping):
        example = os.path.join(CLIENT, "examples", "spatial_joint_damping.py")
        return self.procs.start([sys.executable, example, "--port", str(port), "--damping", str(damping),
                                 "--credentials", self.credentials(port),
                                 "--start-timeout-s", "60", "--idle-timeout-s", "60"], env=python_env())

    def test_a_python_controller_drives_the_3d_plant(self):
        scenario = "scenarios/demo-spatial-free-fall-lossless.toml"
        # Undamped: zero torques, the scenario's own (Rust) zero law, bit for bit.
        port = free_port()
        out = os.path.join(self.tmp.name, "spatial-zero")
        plant = self.plant(scenario, port, out)
        s = self.check_python(self.spatial_python(port, 0.0))
        summary = self.check_plant(plant, out)
        self.assertTrue(summary["passed"])
        self.assertEqual(s["answered"], summary["steps"] + 1)
        # The sphere's quaternion reached Python as a unit quaternion.
        self.assertLess(s["largest_quaternion_norm_error"], 1e-12)
        ref = os.path.join(self.tmp.name, "spatial-sim")
        self.sim(scenario, ref)
        with open(os.path.join(out, "trajectory.csv"), "rb") as a, open(os.path.join(ref, "trajectory.csv"), "rb") as b:
            self.assertTrue(a.read() == b.read(), "co-simulated trajectory differs from handsim sim")

        # Damped: the torques do negative work and the energy balance still closes. The
        # scenario's "no work" expectation does not hold here, so it is left out.
        with open(os.path.join(REPO, scenario), encoding="utf-8") as f:
            text = f.read()
        no_work = '[[expect]]\nsignal = "energy.input_work_j"\nmax_abs = 0.0\nnote = "Zero torques do no work."\n'
        self.assertIn(no_work, text)
        damped = os.path.join(self.tmp.name, "damped.toml")
        with open(damped, "w", encoding="utf-8") as f:
            f.write(text.replace(no_work, ""))
        port = free_port()
        out = os.path.join(self.tmp.name, "spatial-damped")
        plant = self.plant(damped, port, out)
        s = self.check_python(self.spatial_python(port, 0.02))
        summary = self.check_plant(plant, out)
        self.assertTrue(summary["passed"], summary)
        final = summary["final_values"]
        self.assertLess(final["energy.input_work_j"], -1e-4, final)
        self.assertLessEqual(abs(final["energy.balance_error_j"]), 2.5e-10, final)
        self.assertEqual(summary["lockstep"]["rejected"], {})


if __name__ == "__main__":
    unittest.main()
