"""The loopback bus credentials (the twin of ``bus::config::Credentials``).

The plant admits only sessions that present the user and password of its credentials file
(Zenoh's ``transport/auth/usrpwd``). The file is TOML, mode 0600::

    user = "handsim-…"
    password = "…"

Without an explicit file, a session on ``tcp/127.0.0.1:PORT`` uses this user's file of the
port, which the plant creates: ``$XDG_RUNTIME_DIR/handsim/port-PORT.toml``, else
``$TMPDIR/handsim-UID/port-PORT.toml`` (``/tmp`` without ``TMPDIR``).
"""

import os
import re
import stat
import time
import tomllib
from pathlib import Path

_USER = re.compile(r"[A-Za-z0-9._-]{1,64}")
_PASSWORD = re.compile(r"[\x21-\x7e]{1,256}")
_LOOPBACK = re.compile(r"tcp/127\.0\.0\.1:(\d+)")


class CredentialsError(Exception):
    """A credentials file that cannot be used; the message names the file and why."""


def port_credentials_path(port):
    """This user's credentials file of the loopback ``port`` (as the Rust plant names it)."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if runtime:
        directory = Path(runtime) / "handsim"
    else:
        directory = Path(os.environ.get("TMPDIR") or "/tmp") / f"handsim-{os.getuid()}"
    return directory / f"port-{port}.toml"


def default_path(endpoint):
    """The credentials file of ``endpoint`` without an explicit one: the port's, for a loopback
    endpoint; ``None`` for any other (no authentication is configured)."""
    m = _LOOPBACK.fullmatch(endpoint)
    return port_credentials_path(int(m.group(1))) if m else None


def load(path, timeout_s=10.0):
    """``(user, password)`` of the file at ``path``, waiting up to ``timeout_s`` for it to exist
    (the plant may be creating it); refuses a file other users may read or write."""
    path = Path(path)
    give_up = time.monotonic() + timeout_s
    while not path.exists():
        if time.monotonic() >= give_up:
            raise CredentialsError(f"bus credentials {path}: no such file after {timeout_s} s "
                                   "(the plant creates it: is it running? else pass the plant's file)")
        time.sleep(0.02)
    mode = stat.S_IMODE(path.stat().st_mode)
    if mode & 0o077:
        raise CredentialsError(f"bus credentials {path}: mode {mode:03o} lets other users read or write it "
                               "(chmod 600 it)")
    try:
        table = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise CredentialsError(f"bus credentials {path}: {e}") from None
    unknown = sorted(set(table) - {"user", "password"})
    if unknown:
        raise CredentialsError(f"bus credentials {path}: unknown keys {unknown}")
    user, password = table.get("user"), table.get("password")
    if not isinstance(user, str) or not _USER.fullmatch(user):
        raise CredentialsError(f"bus credentials {path}: user {user!r} is not 1 to 64 of A-Z a-z 0-9 - _ .")
    if not isinstance(password, str) or not _PASSWORD.fullmatch(password):
        raise CredentialsError(f"bus credentials {path}: the password is not 1 to 256 printable ASCII "
                               "characters without spaces")
    return user, password
