"""The bus credentials file, read as the Rust plant writes and checks it."""

import json
import os
import tempfile
import unittest

from handsim_client import credentials
from handsim_client.client import HandsimError, zenoh_config


class CredentialsFile(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory(prefix="handsim-credentials-")
        self.path = os.path.join(self.tmp.name, "bus.toml")

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, text, mode=0o600):
        with open(self.path, "w", encoding="utf-8") as f:
            f.write(text)
        os.chmod(self.path, mode)

    def test_a_good_file_sets_user_and_password_and_no_gossip(self):
        self.write('# comment\nuser = "handsim-ab12"\npassword = "p:q=r"\n')
        self.assertEqual(credentials.load(self.path), ("handsim-ab12", "p:q=r"))
        c = zenoh_config("tcp/127.0.0.1:7000", credentials=self.path)
        self.assertEqual(json.loads(c.get_json("transport/auth/usrpwd/user")), "handsim-ab12")
        self.assertEqual(json.loads(c.get_json("transport/auth/usrpwd/password")), "p:q=r")
        self.assertEqual(c.get_json("scouting/gossip/enabled"), "false")

    def test_bad_files_are_refused_naming_the_file_and_the_problem(self):
        for text, mode, said in [
            ('user = "u"\npassword = "p"\n', 0o644, "mode 644"),
            ('user = "u:x"\npassword = "p"\n', 0o600, "user 'u:x'"),
            ('user = "u"\npassword = "a b"\n', 0o600, "password"),
            ('user = "u"\n', 0o600, "password"),
            ('user = "u"\npassword = "p"\nrole = "x"\n', 0o600, "role"),
            ("user = ", 0o600, self.path),
        ]:
            self.write(text, mode)
            with self.assertRaises(HandsimError) as e:
                zenoh_config("tcp/127.0.0.1:7000", credentials=self.path)
            self.assertIn(self.path, str(e.exception))
            self.assertIn(said, str(e.exception))

    def test_a_missing_file_is_waited_for_then_refused(self):
        with self.assertRaises(credentials.CredentialsError) as e:
            credentials.load(os.path.join(self.tmp.name, "missing.toml"), timeout_s=0.05)
        self.assertIn("missing.toml", str(e.exception))

    def test_the_default_is_the_ports_file_on_loopback_only(self):
        self.assertEqual(credentials.default_path("tcp/127.0.0.1:7447").name, "port-7447.toml")
        self.assertIsNone(credentials.default_path("tcp/10.0.0.1:7447"))


if __name__ == "__main__":
    unittest.main()
