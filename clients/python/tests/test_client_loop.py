"""The client's lockstep loop against a minimal plant written here in Python, over real Zenoh on
loopback (no Rust plant needed): handshake, liveliness token, answers, takeover and reset,
local validation, run_finished, clean shutdown. Every wait is bounded."""

import os
import queue
import socket
import sys
import threading
import time
import unittest

import msgpack
import zenoh

import handsim_client
from handsim_client import CommandError, keys

S = "test"
TIMEOUT = 10.0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class FakePlant:
    """Listens on tcp/127.0.0.1:PORT; answers description queries; publishes states; collects commands.
    Admits the user of the port's default credentials file, which it writes as the Rust plant does."""

    INSTANCE = "fake-plant-1"

    def __init__(self, joint_count=2):
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.credentials = handsim_client.credentials.port_credentials_path(self.port)
        self.credentials.parent.mkdir(mode=0o700, exist_ok=True)
        dictionary = self.credentials.with_suffix(".dictionary")
        for path, text in [(self.credentials, 'user = "fake"\npassword = "secret"\n'), (dictionary, "fake:secret\n")]:
            with open(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600), "w") as f:
                f.write(text)
        c = zenoh.Config()
        c.insert_json5("mode", '"peer"')
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("listen/endpoints", f'["{self.endpoint}"]')
        c.insert_json5("connect/endpoints", "[]")
        c.insert_json5("transport/auth/usrpwd/dictionary_file", f'"{dictionary}"')
        self.z = zenoh.open(c)
        dictionary.unlink()
        self.n = joint_count
        self.description = msgpack.packb({
            "schema_version": handsim_client.protocol.SCHEMA_VERSION, "session": S, "scenario": "fake", "control_period_ns": 1000000,
            "fingers": [{"name": "f", "joints": [f"f.q{j + 1}" for j in range(joint_count)], "dof": joint_count}],
            "joint_count": joint_count, "object": "none",
            "sensors": {"object_position": False, "object_angle": False}, "instance": self.INSTANCE,
        })
        self.commands = queue.SimpleQueue()
        self.tokens = queue.SimpleQueue()
        self.q = self.z.declare_queryable(keys.description(S), lambda query: query.reply(keys.description(S), self.description))
        self.cmd_sub = self.z.declare_subscriber(keys.command(S), lambda s: self.commands.put(msgpack.unpackb(s.payload.to_bytes())))
        self.live = self.z.liveliness().declare_subscriber(
            f"handsim/{S}/controllers/*/*", lambda s: self.tokens.put((str(s.key_expr), s.kind)), history=True)
        self.state_pub = self.z.declare_publisher(keys.state(S))
        self.event_pub = self.z.declare_publisher(keys.event(S))

    def wait_token(self, cid):
        key, kind = self.tokens.get(timeout=TIMEOUT)
        assert key.startswith(f"handsim/{S}/controllers/{cid}/") and kind == zenoh.SampleKind.PUT, (key, kind)

    def state(self, k, active, q=None, instance=None):
        self.state_pub.put(msgpack.packb({
            "k": k, "time_ns": k * 1000000, "active_controller": active,
            "q_rad": q if q is not None else [0.1 * k] * self.n, "qdot_rad_per_s": [0.0] * self.n,
            "object_position_m": None, "object_angle_rad": None, "object_angular_velocity_rad_per_s": None,
            "instance": instance or self.INSTANCE,
        }))

    def rejected(self, k, controller_id, instance, kind):
        self.event_pub.put(msgpack.packb({"event": "command_rejected", "controller_id": controller_id,
                                          "instance": instance, "k": k, "reason": {"kind": kind}}))

    def command(self):
        return self.commands.get(timeout=TIMEOUT)

    def finish(self, k):
        self.event_pub.put(msgpack.packb({"event": "run_finished", "k": k, "reason": {"kind": "completed"}}))

    def close(self):
        self.z.close()
        self.credentials.unlink()


class ClientThread(threading.Thread):
    def __init__(self, controller, **kw):
        super().__init__(daemon=True)
        self.controller, self.kw = controller, kw
        self.summary = self.error = None

    def run(self):
        try:
            self.summary = handsim_client.run(self.controller, session=S, start_timeout_s=TIMEOUT,
                                              idle_timeout_s=TIMEOUT, **self.kw)
        except BaseException as e:  # noqa: BLE001 (reported to the test)
            self.error = e


class Law:
    def __init__(self):
        self.resets = []
        self.seen = []

    def reset(self):
        self.resets.append(len(self.seen))

    def step(self, obs):
        self.seen.append(obs.k)
        return [-q for q in obs.q_rad]

    def signals(self):
        return {"last_k": float(self.seen[-1])}


class LockstepLoop(unittest.TestCase):
    def setUp(self):
        self.plant = FakePlant()

    def tearDown(self):
        self.plant.close()

    def start(self, controller, cid="py", **kw):
        t = ClientThread(controller, endpoint=self.plant.endpoint, controller_id=cid, **kw)
        t.start()
        self.plant.wait_token(cid)
        return t

    def test_answers_each_state_then_returns_a_summary(self):
        law = Law()
        t = self.start(law)
        instance = None
        for k in range(50):
            self.plant.state(k, "py")
            c = self.plant.command()
            self.assertEqual((c["k"], c["controller_id"]), (k, "py"))
            self.assertEqual(c["torques_nm"], [-0.1 * k] * 2)
            self.assertEqual(c["signals"], [["last_k", float(k)]])
            self.assertIsInstance(c["instance"], str)
            instance = instance or c["instance"]
            self.assertEqual(c["instance"], instance)
        self.plant.finish(50)
        t.join(TIMEOUT)
        self.assertFalse(t.is_alive())
        self.assertIsNone(t.error)
        s = t.summary
        self.assertTrue(s.completed)
        self.assertEqual((s.answered, s.first_k, s.last_k, s.finished_k, s.takeovers), (50, 0, 49, 50, 1))
        self.assertEqual(s.description["joint_count"], 2)
        self.assertEqual(law.resets, [0])
        # Clean shutdown: the token is withdrawn.
        key, kind = self.plant.tokens.get(timeout=TIMEOUT)
        self.assertEqual(kind, zenoh.SampleKind.DELETE)

    def test_standby_and_reset_on_each_takeover(self):
        law = Law()
        t = self.start(law)
        active = ["other"] * 3 + ["py"] * 3 + ["other"] * 2 + ["py"] * 2
        for k, who in enumerate(active):
            self.plant.state(k, who)
            if who == "py":
                self.assertEqual(self.plant.command()["k"], k)
            else:
                time.sleep(0.02)
        self.plant.finish(len(active))
        t.join(TIMEOUT)
        self.assertIsNone(t.error)
        self.assertEqual(law.seen, [3, 4, 5, 8, 9])
        self.assertEqual(law.resets, [0, 3])  # before k = 3 and before k = 8
        self.assertEqual((t.summary.takeovers, t.summary.standby_states, t.summary.answered), (2, 5, 5))
        self.assertTrue(self.plant.commands.empty())

    def test_a_plant_that_leaves_without_finishing_ends_the_run_with_plant_gone(self):
        token = self.plant.z.liveliness().declare_token(keys.plant_token(S))
        t = self.start(lambda obs: [0.0, 0.0])
        for k in range(3):
            self.plant.state(k, "py")
            self.plant.command()
        token.undeclare()  # as when the plant process dies: its token disappears
        t.join(TIMEOUT)
        self.assertFalse(t.is_alive())
        self.assertIsInstance(t.error, handsim_client.PlantGone)
        self.assertIn("left without finishing the run (last state answered: 2)", str(t.error))
        key, kind = self.plant.tokens.get(timeout=TIMEOUT)
        self.assertEqual(kind, zenoh.SampleKind.DELETE)

    def test_undecodable_states_are_counted(self):
        t = self.start(lambda obs: [0.0, 0.0])
        self.plant.state_pub.put(b"\xc1not msgpack")
        self.plant.state(0, "py")
        self.assertEqual(self.plant.command()["k"], 0)
        self.plant.finish(1)
        t.join(TIMEOUT)
        self.assertEqual(t.summary.undecodable_states, 1)

    def test_bad_torques_stop_the_run_with_a_clear_error(self):
        def step(obs):
            return [0.0, float("nan")] if obs.k == 2 else [0.0, 0.0]

        t = self.start(step)
        for k in range(2):
            self.plant.state(k, "py")
            self.plant.command()
        self.plant.state(2, "py")
        t.join(TIMEOUT)
        self.assertFalse(t.is_alive())
        self.assertIsInstance(t.error, CommandError)
        self.assertIn("torques[1] = nan is not finite", str(t.error))
        key, kind = self.plant.tokens.get(timeout=TIMEOUT)
        self.assertEqual(kind, zenoh.SampleKind.DELETE)
        self.assertTrue(self.plant.commands.empty())

    def test_wrong_length_names_the_joint_count(self):
        t = self.start(lambda obs: [0.0])
        self.plant.state(0, "py")
        t.join(TIMEOUT)
        self.assertRegex(str(t.error), "returned 1 torques; the plant has 2 joints")

    def test_states_of_another_instance_or_out_of_order_are_ignored_and_counted(self):
        law = Law()
        t = self.start(law)
        self.plant.state(0, "py")
        self.assertEqual(self.plant.command()["k"], 0)
        # A stranger's states (another instance), then the plant's state 0 again and a reordered
        # one: none is answered; the plant's next state is.
        for k in (1, 2):
            self.plant.state(k, "py", q=[0.5, 0.5], instance="stranger")
        self.plant.state(0, "py")
        self.plant.state(3, "other")
        self.plant.state(2, "py")
        self.plant.state(3, "py")
        self.assertEqual(self.plant.command()["k"], 3)
        self.plant.finish(4)
        t.join(TIMEOUT)
        self.assertIsNone(t.error)
        s = t.summary
        self.assertEqual((s.foreign_states, s.stale_states, s.answered), (2, 2, 2))
        self.assertEqual(law.seen, [0, 3])
        self.assertTrue(self.plant.commands.empty())

    def test_a_garbage_description_reply_is_skipped_and_named(self):
        stranger = self.plant.z.declare_queryable(keys.description(S),
                                                  lambda query: query.reply(keys.description(S), b"\xc1garbage"))
        try:
            t = self.start(lambda obs: [0.0, 0.0])
            self.plant.state(0, "py")
            self.assertEqual(self.plant.command()["k"], 0)
            self.plant.finish(1)
            t.join(TIMEOUT)
        finally:
            stranger.undeclare()
        self.assertIsNone(t.error)
        # The replies arrive in either order: the garbage one is named if it came first.
        for skipped in t.summary.skipped_descriptions:
            self.assertIn("undecodable", skipped)

    def test_only_garbage_description_replies_are_a_timeout_naming_them(self):
        self.plant.q.undeclare()
        stranger = self.plant.z.declare_queryable(keys.description(S),
                                                  lambda query: query.reply(keys.description(S), b"\xc1garbage"))
        try:
            with self.assertRaises(handsim_client.RunTimeout) as e:
                handsim_client.run(lambda obs: [0.0, 0.0], endpoint=self.plant.endpoint, session=S,
                                   controller_id="py", start_timeout_s=1.0)
        finally:
            stranger.undeclare()
        self.assertIn("no valid plant description on handsim/test/description", str(e.exception))
        self.assertIn("undecodable (8 bytes", str(e.exception))

    def test_its_own_duplicate_id_rejection_ends_the_run_naming_it(self):
        t = self.start(lambda obs: [0.0, 0.0])
        self.plant.state(0, "py")
        c = self.plant.command()
        # Another process's rejection (same id, another instance) and a late answer's are counted.
        self.plant.rejected(0, "py", "someone-else", "duplicate_id")
        self.plant.rejected(0, "py", c["instance"], "wrong_step")
        self.plant.state(1, "py")
        self.assertEqual(self.plant.command()["k"], 1)
        self.plant.rejected(1, "py", c["instance"], "duplicate_id")
        t.join(TIMEOUT)
        self.assertFalse(t.is_alive())
        self.assertIsInstance(t.error, handsim_client.Rejected)
        self.assertIn("duplicate_id", str(t.error))
        self.assertIn("another process has bound this controller id", str(t.error))
        key, kind = self.plant.tokens.get(timeout=TIMEOUT)
        self.assertEqual(kind, zenoh.SampleKind.DELETE)

    def test_a_plant_of_another_size_is_refused(self):
        # Its description is skipped as not fitting; no other comes: a timeout naming why.
        with self.assertRaises(handsim_client.RunTimeout) as e:
            handsim_client.run(lambda obs: [0.0] * 3, endpoint=self.plant.endpoint, session=S, controller_id="py",
                               joint_count=3, start_timeout_s=1.0)
        self.assertIn("instance 'fake-plant-1' does not fit: plant has 2 joints", str(e.exception))


class NoPlant(unittest.TestCase):
    def test_no_plant_is_a_clear_error(self):
        t0 = time.monotonic()
        with self.assertRaises(handsim_client.HandsimError):
            handsim_client.run(lambda obs: [], endpoint=f"tcp/127.0.0.1:{free_port()}", start_timeout_s=1.0)
        self.assertLess(time.monotonic() - t0, 15.0)

    def test_bad_names_are_refused_before_connecting(self):
        with self.assertRaises(ValueError):
            handsim_client.run(lambda obs: [], controller_id="a/b")


if __name__ == "__main__":
    unittest.main()
