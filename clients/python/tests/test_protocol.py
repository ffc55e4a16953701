"""Offline tests of the wire format against the schema (schemas/src/*.rs) and of the local checks."""

import math
import os
import re
import unittest

import msgpack

from handsim_client import (
    SCHEMA_VERSION,
    ENCODING,
    CommandError,
    ProtocolError,
    decode_description,
    decode_event,
    decode_state,
    encode_command,
    is_valid_name,
    keys,
    validate_torques,
)
from handsim_client import protocol
from handsim_client.protocol import FATAL_REJECTIONS, Observation, StateOrder, encode_activate_request, rejection_of

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
SCHEMAS = os.path.join(REPO, "schemas", "src")


def rust_struct_body(name):
    with open(os.path.join(SCHEMAS, "messages.rs"), encoding="utf-8") as f:
        src = f.read()
    m = re.search(r"pub struct " + name + r" \{(.*?)\n\}", src, re.S)
    if m is None:
        raise AssertionError(f"struct {name} not found in messages.rs")
    return m.group(1)


def rust_struct_fields(name):
    """Field names of `pub struct NAME { … }` in schemas/src/messages.rs (serde keeps them as is)."""
    return re.findall(r"^\s*pub (\w+):", rust_struct_body(name), re.M)


def rust_defaulted_fields(name):
    """Fields of NAME with a `#[serde(default…)]` attribute (may be absent on the wire)."""
    return re.findall(r"#\[serde\(default[^\n]*\n(?:\s*(?:///|#)[^\n]*\n)*\s*pub (\w+):", rust_struct_body(name))


def state_map(**over):
    m = {
        "k": 3,
        "time_ns": 750000,
        "active_controller": "py",
        "q_rad": [0.1, 0.2],
        "qdot_rad_per_s": [0.0, -1.5],
        "object_position_m": [0.075, 0.21],
        "object_angle_rad": None,
        "object_angular_velocity_rad_per_s": None,
        "object_3d": None,
        "instance": "0f3a",
    }
    m.update(over)
    return m


class SchemaAgreement(unittest.TestCase):
    def test_constants_match_the_rust_crate(self):
        with open(os.path.join(SCHEMAS, "lib.rs"), encoding="utf-8") as f:
            lib = f.read()
        self.assertIn(f"pub const SCHEMA_VERSION: u32 = {SCHEMA_VERSION};", lib)
        self.assertIn(f'pub const ENCODING: &str = "{ENCODING}";', lib)

    def test_command_fields_are_the_schema_fields(self):
        fields = set(rust_struct_fields("Command"))
        required = fields - set(rust_defaulted_fields("Command"))
        self.assertEqual(required, {"k", "controller_id", "torques_nm"})
        # Without signals the key is omitted (Rust: skip_serializing_if = "Vec::is_empty").
        m = msgpack.unpackb(encode_command(7, "py", [1.0], None))
        self.assertEqual(m, {"k": 7, "controller_id": "py", "torques_nm": [1.0], "instance": None})
        self.assertTrue(required <= set(m) <= fields, (required, set(m), fields))
        m = msgpack.unpackb(encode_command(7, "py", [1.0, -2.5], "zid", [["f_d_n", 1.5]]))
        self.assertEqual(m, {"k": 7, "controller_id": "py", "torques_nm": [1.0, -2.5], "instance": "zid",
                             "signals": [["f_d_n", 1.5]]})
        if "signals" in fields:  # Command.signals: Vec<(String, f64)>, pairs as 2-arrays
            self.assertEqual(set(m), fields)
            self.assertIn("pub signals: Vec<(String, f64)>,", rust_struct_body("Command"))

    def test_torques_travel_as_float64(self):
        payload = encode_command(0, "py", [0.1], None)
        # 0xcb = MessagePack float 64: bit-exact torques, as rmp-serde decodes them into f64.
        self.assertIn(b"\xcb" + __import__("struct").pack(">d", 0.1), payload)
        self.assertIsNone(msgpack.unpackb(payload)["instance"])

    def test_state_fields_are_the_schema_fields(self):
        self.assertEqual(sorted(state_map()), sorted(rust_struct_fields("State")))

    def test_activate_request(self):
        self.assertEqual(sorted(msgpack.unpackb(encode_activate_request("b"))),
                         rust_struct_fields("ActivateRequest"))

    def test_key_expressions(self):
        with open(os.path.join(SCHEMAS, "keys.rs"), encoding="utf-8") as f:
            src = f.read()
        for suffix in ("description", "state", "command", "event", "ground_truth", "ground_truth_spatial",
                       "control/active", "controllers"):
            self.assertIn(f'"{suffix}"', src)
        self.assertEqual(keys.description("s1"), "handsim/s1/description")
        self.assertEqual(keys.state("s1"), "handsim/s1/state")
        self.assertEqual(keys.command("s1"), "handsim/s1/command")
        self.assertEqual(keys.event("s1"), "handsim/s1/event")
        self.assertEqual(keys.ground_truth("s1"), "handsim/s1/ground_truth")
        self.assertEqual(keys.ground_truth_spatial("s1"), "handsim/s1/ground_truth_spatial")
        self.assertEqual(keys.control_active("s1"), "handsim/s1/control/active")
        self.assertEqual(keys.controller_token("s1", "pd", "ab12"), "handsim/s1/controllers/pd/ab12")

    def test_names_are_single_plain_chunks(self):
        for ok in ["default", "pd", "run-3", "a_b.c", "X9", "x" * 64]:
            self.assertTrue(is_valid_name(ok), ok)
        for bad in ["", "a/b", "*", "a*", "**", "$x", "a?", "a#", "a b", "é", "x" * 65, None, 3]:
            self.assertFalse(is_valid_name(bad), bad)


class Decoding(unittest.TestCase):
    def test_state(self):
        obs = decode_state(msgpack.packb(state_map()))
        self.assertEqual((obs.k, obs.time_ns, obs.active_controller), (3, 750000, "py"))
        self.assertEqual(obs.q_rad, [0.1, 0.2])
        self.assertEqual(obs.qdot_rad_per_s, [0.0, -1.5])
        self.assertEqual(obs.object_position_m, [0.075, 0.21])
        self.assertIsNone(obs.object_angle_rad)
        self.assertIsNone(obs.object_angular_velocity_rad_per_s)
        self.assertAlmostEqual(obs.time_s, 7.5e-4)
        self.assertEqual(obs.joint_count, 2)
        self.assertEqual(obs.instance, "0f3a")

    def test_state_with_every_sensor_and_integer_values(self):
        obs = decode_state(msgpack.packb(state_map(object_angle_rad=-0.2, object_angular_velocity_rad_per_s=1,
                                                   q_rad=[0, 1])))
        self.assertEqual(obs.object_angle_rad, -0.2)
        self.assertEqual(obs.object_angular_velocity_rad_per_s, 1.0)
        self.assertIsInstance(obs.q_rad[0], float)

    def test_state_of_a_3d_plant(self):
        o = {"position_in_world_m": [0.0, 0.1, 0.2], "velocity_in_world_m_per_s": [0, 0, -1.5],
             "orientation_wxyz": [1.0, 0.0, 0.0, 0.0], "angular_velocity_in_world_rad_per_s": None}
        self.assertEqual(sorted(o), sorted(rust_struct_fields("ObjectState3d")))
        obs = decode_state(msgpack.packb(state_map(object_position_m=None, object_3d=o)))
        self.assertEqual(obs.object_3d["velocity_in_world_m_per_s"], [0.0, 0.0, -1.5])
        self.assertIsInstance(obs.object_3d["velocity_in_world_m_per_s"][0], float)
        self.assertEqual(obs.object_3d["orientation_wxyz"], [1.0, 0.0, 0.0, 0.0])
        self.assertIsNone(obs.object_3d["angular_velocity_in_world_rad_per_s"])
        # A planar plant that predates the field.
        m = state_map()
        del m["object_3d"]
        self.assertIsNone(decode_state(msgpack.packb(m)).object_3d)
        for bad in [dict(o, orientation_wxyz=[1.0, 0.0, 0.0]), dict(o, position_in_world_m=["x", 0, 0]), [1, 2]]:
            with self.assertRaises(ProtocolError, msg=bad):
                decode_state(msgpack.packb(state_map(object_3d=bad)))
        del o["orientation_wxyz"]
        with self.assertRaisesRegex(ProtocolError, "state.object_3d: missing field 'orientation_wxyz'"):
            decode_state(msgpack.packb(state_map(object_3d=o)))

    def test_the_fast_path_gives_what_the_checked_path_gives(self):
        # decode_state takes a fast path for what a planar Rust plant sends; every valid state
        # decodes as the field-by-field checks decode it.
        o = {"position_in_world_m": [0.0, 0.1, 0.2], "velocity_in_world_m_per_s": [0.0, 0.0, -1.5],
             "orientation_wxyz": [1.0, 0.0, 0.0, 0.0], "angular_velocity_in_world_rad_per_s": None}
        for over in [{}, dict(object_angle_rad=-0.2, object_angular_velocity_rad_per_s=1.5),
                     dict(object_position_m=None), dict(q_rad=[0, 1]), dict(object_angular_velocity_rad_per_s=1),
                     dict(q_rad=[], qdot_rad_per_s=[]), dict(object_position_m=None, object_3d=o),
                     dict(future_field=[1, 2])]:
            m = state_map(**over)
            fast = decode_state(msgpack.packb(m), description={"d": 1})
            checked = protocol._decode_state_checked(m, {"d": 1})
            for name in Observation.__slots__:
                self.assertEqual(getattr(fast, name), getattr(checked, name), (over, name))
                self.assertIs(type(getattr(fast, name)), type(getattr(checked, name)), (over, name))
        # A missing optional value is an error on both paths, not a None.
        m = state_map()
        del m["object_angle_rad"]
        with self.assertRaisesRegex(ProtocolError, "missing field 'object_angle_rad'"):
            decode_state(msgpack.packb(m))

    def test_unknown_fields_are_ignored(self):
        obs = decode_state(msgpack.packb(state_map(future_field={"x": 1})))
        self.assertEqual(obs.k, 3)

    def test_missing_or_mistyped_fields_are_errors(self):
        for field in set(state_map()) - set(rust_defaulted_fields("State")):
            m = state_map()
            del m[field]
            with self.assertRaisesRegex(ProtocolError, f"missing field '{field}'"):
                decode_state(msgpack.packb(m))
        for bad in [dict(k="3"), dict(k=True), dict(q_rad=[0.1, "x"]), dict(qdot_rad_per_s=[0.0]),
                    dict(object_position_m=[1.0]), dict(active_controller=None), dict(time_ns=-1)]:
            with self.assertRaises(ProtocolError, msg=bad):
                decode_state(msgpack.packb(state_map(**bad)))
        with self.assertRaisesRegex(ProtocolError, "undecodable state"):
            decode_state(b"\xc1garbage")
        with self.assertRaisesRegex(ProtocolError, "expected a map"):
            decode_state(msgpack.packb([1, 2]))

    def test_description(self):
        fields = rust_struct_fields("Description")
        d = {
            "schema_version": 1, "session": "default", "scenario": "x", "control_period_ns": 250000,
            "fingers": [{"name": "left", "joints": ["left.q1"], "dof": 1, "tip_radius_m": 0.02}], "joint_count": 1,
            "object": "disc", "object_geometry": {"radius_m": 0.05, "faces": []},
            "sensors": {"object_position": True, "object_angle": False}, "space": "planar", "instance": "0f3a",
        }
        self.assertEqual(sorted(d), sorted(fields))
        self.assertEqual(rust_defaulted_fields("Description"), ["space"])
        self.assertEqual(decode_description(msgpack.packb(dict(d, space="spatial")))["space"], "spatial")
        with self.assertRaisesRegex(ProtocolError, "space 'cubic'"):
            decode_description(msgpack.packb(dict(d, space="cubic")))
        older = dict(d)
        del older["space"]
        self.assertEqual(decode_description(msgpack.packb(older))["space"], "planar")
        self.assertEqual(sorted(d["fingers"][0]), sorted(rust_struct_fields("FingerDescription")))
        self.assertEqual(sorted(d["sensors"]), sorted(rust_struct_fields("Sensors")))
        self.assertEqual(decode_description(msgpack.packb(d))["joint_count"], 1)
        with self.assertRaisesRegex(ProtocolError, "missing field 'instance'"):
            decode_description(msgpack.packb({f: v for f, v in d.items() if f != "instance"}))
        del d["sensors"]["object_angle"]
        with self.assertRaises(ProtocolError):
            decode_description(msgpack.packb(d))

    def test_events_are_tagged_maps(self):
        e = decode_event(msgpack.packb({"event": "run_finished", "k": 10, "reason": {"kind": "completed"}}))
        self.assertEqual(e["reason"]["kind"], "completed")
        with open(os.path.join(SCHEMAS, "messages.rs"), encoding="utf-8") as f:
            src = f.read()
        self.assertIn('#[serde(tag = "event", rename_all = "snake_case")]', src)
        self.assertIn("RunFinished { k: u64, reason: FinishReason }", src)
        with self.assertRaises(ProtocolError):
            decode_event(msgpack.packb({"k": 1}))


class Identity(unittest.TestCase):
    def test_own_rejections_are_recognised_by_id_and_instance(self):
        def rejected(cid, inst, kind="duplicate_id"):
            return {"event": "command_rejected", "controller_id": cid, "instance": inst, "k": 4, "reason": {"kind": kind}}

        self.assertEqual(rejection_of(rejected("py", "me"), "py", "me"), "duplicate_id")
        self.assertEqual(rejection_of(rejected("py", "me", "wrong_step"), "py", "me"), "wrong_step")
        # Another process under the same id (or a sender without instance) is not this one.
        self.assertIsNone(rejection_of(rejected("py", "other"), "py", "me"))
        self.assertIsNone(rejection_of(rejected("py", None), "py", "me"))
        self.assertIsNone(rejection_of(rejected("pd", "me"), "py", "me"))
        self.assertIsNone(rejection_of({"event": "run_finished", "k": 1}, "py", "me"))
        self.assertEqual(set(FATAL_REJECTIONS), {"duplicate_id", "no_token", "wrong_length", "non_finite", "undecodable"})
        with open(os.path.join(SCHEMAS, "messages.rs"), encoding="utf-8") as f:
            self.assertIn("instance: Option<String>,\n        k: u64,", f.read())

    def test_states_are_taken_in_k_order_each_answered_once(self):
        order = StateOrder()
        self.assertTrue(order.admit(0))
        order.answered(0)
        self.assertFalse(order.admit(0), "already answered")
        self.assertTrue(order.admit(5))
        self.assertTrue(order.admit(5), "seen, not answered: a takeover at the same k")
        self.assertFalse(order.admit(4), "below the highest seen")
        order.answered(5)
        self.assertFalse(order.admit(5))
        self.assertTrue(order.admit(6))


class LocalValidation(unittest.TestCase):
    def test_good_torques(self):
        self.assertEqual(validate_torques([1, 2.5, -0.0], 3), [1.0, 2.5, -0.0])
        self.assertEqual(validate_torques((0.0,), 1), [0.0])

    def test_each_problem_is_named(self):
        cases = [
            (None, 2, "returned None"),
            (3.0, 2, "returned a float"),
            ("ab", 2, "returned a str"),
            ([1.0], 2, "returned 1 torques; the plant has 2 joints"),
            ([1.0, 2.0, 3.0], 2, "returned 3 torques"),
            ([1.0, float("nan")], 2, r"torques\[1\] = nan is not finite"),
            ([math.inf, 0.0], 2, r"torques\[0\] = inf is not finite"),
            ([0.0, -math.inf], 2, r"torques\[1\] = -inf"),
            ([0.0, "1"], 2, r"torques\[1\] = '1' is a str"),
            ([None, 0.0], 2, r"torques\[0\] = None"),
            ([True, 0.0], 2, r"torques\[0\] = True is a bool"),
            ([1j, 0.0], 2, r"torques\[0\] = 1j is a complex"),
        ]
        for torques, n, message in cases:
            with self.assertRaisesRegex(CommandError, message, msg=repr(torques)):
                validate_torques(torques, n)

    def test_signals(self):
        from handsim_client import validate_signals
        self.assertEqual(validate_signals({"a": 1, "b": 2.5}), [["a", 1.0], ["b", 2.5]])
        self.assertEqual(validate_signals([("a", 1.0)]), [["a", 1.0]])
        self.assertEqual(validate_signals(None), [])
        for bad, message in [({"a": "x"}, "signal 'a' = 'x' is a str"), ({"": 1.0}, "signal name ''"),
                             ({3: 1.0}, "signal name 3"), ([1.0], "signals must be")]:
            with self.assertRaisesRegex(CommandError, message):
                validate_signals(bad)

    def test_command_error_is_a_value_error(self):
        self.assertTrue(issubclass(CommandError, ValueError))


if __name__ == "__main__":
    unittest.main()
