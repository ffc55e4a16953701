"""The handsim bus messages in Python: MessagePack maps with named fields (``handsim-schemas``).

Pure functions, no Zenoh: what is encoded and decoded, and the local checks of a command.
Field names are those of ``schemas/src/messages.rs`` (``handsim schema`` prints them as JSON
Schemas). Decoders ignore unknown fields (forward compatibility) and raise
:class:`ProtocolError` when a required one is missing or has the wrong type.
"""

import math
from numbers import Real

import msgpack

#: Version of the message schemas this client speaks (``handsim_schemas::SCHEMA_VERSION``).
SCHEMA_VERSION = 6
#: Zenoh encoding of every payload.
ENCODING = "application/msgpack"


class ProtocolError(Exception):
    """A message that does not follow the schema (or a plant this client cannot serve)."""


class CommandError(ValueError):
    """The torques returned by the user's ``step`` cannot be sent (checked before sending)."""


class keys:
    """Zenoh key expressions, all under ``handsim/<session>/`` (``handsim_schemas::keys``)."""

    ROOT = "handsim"
    DEFAULT_SESSION = "default"

    @staticmethod
    def description(session):
        return f"handsim/{session}/description"

    @staticmethod
    def state(session):
        return f"handsim/{session}/state"

    @staticmethod
    def command(session):
        return f"handsim/{session}/command"

    @staticmethod
    def event(session):
        return f"handsim/{session}/event"

    @staticmethod
    def ground_truth(session):
        return f"handsim/{session}/ground_truth"

    @staticmethod
    def ground_truth_spatial(session):
        return f"handsim/{session}/ground_truth_spatial"

    @staticmethod
    def control_active(session):
        return f"handsim/{session}/control/active"

    @staticmethod
    def controller_token(session, controller_id, instance):
        """The liveliness token of the process ``instance`` (its commands' ``instance``)
        serving ``controller_id``."""
        return f"handsim/{session}/controllers/{controller_id}/{instance}"

    @staticmethod
    def plant_token(session):
        return f"handsim/{session}/plant"


_NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.")


def is_valid_name(name):
    """A session name or controller id: one key chunk of 1–64 of ``[A-Za-z0-9._-]``."""
    return isinstance(name, str) and 0 < len(name) <= 64 and all(c in _NAME_CHARS for c in name)


def _unpack(payload, what):
    try:
        value = msgpack.unpackb(bytes(payload), raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types
        raise ProtocolError(f"undecodable {what}: {e}") from None
    if not isinstance(value, dict):
        raise ProtocolError(f"undecodable {what}: expected a map, got {type(value).__name__}")
    return value


def _field(m, name, types, what, nullable=False):
    if name not in m:
        raise ProtocolError(f"{what}: missing field {name!r}")
    v = m[name]
    if v is None and nullable:
        return None
    if isinstance(v, bool) or not isinstance(v, types):
        raise ProtocolError(f"{what}: field {name!r} has type {type(v).__name__}")
    return v


def _floats(m, name, what, length=None, nullable=False):
    v = m.get(name)
    # Fast path: what the Rust plant sends (a list of float64).
    if type(v) is list and (length is None or len(v) == length) and all(type(x) is float for x in v):
        return v
    v = _field(m, name, (list, tuple), what, nullable)
    if v is None:
        return None
    if length is not None and len(v) != length:
        raise ProtocolError(f"{what}: field {name!r} has {len(v)} values, expected {length}")
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise ProtocolError(f"{what}: field {name!r} holds a {type(x).__name__}")
    return [float(x) for x in v]


SPACES = ("planar", "spatial")

# ``State.object_3d``'s fields and their lengths (world frame; quaternion [w, x, y, z]).
OBJECT_3D_FIELDS = (
    ("position_in_world_m", 3),
    ("velocity_in_world_m_per_s", 3),
    ("orientation_wxyz", 4),
    ("angular_velocity_in_world_rad_per_s", 3),
)


def decode_description(payload):
    """``Description`` payload ⇒ dict (fields of ``schemas``: schema_version, session, scenario,
    control_period_ns, fingers [{name, joints, dof, tip_radius_m}], joint_count, object,
    object_geometry, sensors, space, instance). Checks what a controller needs; the geometry is
    for viewers. ``space`` is ``"planar"`` or ``"spatial"`` (a 3-D plant, whose states carry
    ``object_3d``); a plant that predates it is planar. ``instance`` is the plant's id for this
    run, carried by each of its states."""
    what = "description"
    d = _unpack(payload, what)
    d.setdefault("space", "planar")
    if d["space"] not in SPACES:
        raise ProtocolError(f"{what}: space {d['space']!r} is not one of {SPACES}")
    _field(d, "schema_version", int, what)
    _field(d, "session", str, what)
    _field(d, "scenario", str, what)
    _field(d, "control_period_ns", int, what)
    fingers = _field(d, "fingers", (list, tuple), what)
    _field(d, "joint_count", int, what)
    _field(d, "object", str, what)
    _field(d, "instance", str, what)
    sensors = _field(d, "sensors", dict, what)
    for f in fingers:
        if not isinstance(f, dict):
            raise ProtocolError(f"{what}: a finger is not a map")
        _field(f, "name", str, what + ".fingers[]")
        _field(f, "joints", (list, tuple), what + ".fingers[]")
        _field(f, "dof", int, what + ".fingers[]")
    for s in ("object_position", "object_angle"):
        if s not in sensors or not isinstance(sensors[s], bool):
            raise ProtocolError(f"{what}.sensors: missing or non-boolean {s!r}")
    return d


class Observation:
    """What the user's ``step`` sees: one decoded ``State`` (plus the plant's description).

    Attributes: ``k``, ``time_ns``, ``time_s``, ``active_controller``, ``q_rad``,
    ``qdot_rad_per_s`` (lists of floats, all joints, finger after finger in model order),
    ``object_position_m`` (``[x, y]`` or ``None``), ``object_angle_rad`` and
    ``object_angular_velocity_rad_per_s`` (counter-clockwise, or ``None``), ``object_3d`` (a 3-D
    plant's object: a dict of ``position_in_world_m``, ``velocity_in_world_m_per_s``,
    ``orientation_wxyz``, ``angular_velocity_in_world_rad_per_s``, each a list or ``None``
    without its sensor; ``None`` for planar plants), ``instance`` (the plant instance that
    published it), ``description`` (dict, or ``None`` when not fetched), ``joint_count``.
    """

    __slots__ = (
        "k",
        "time_ns",
        "active_controller",
        "q_rad",
        "qdot_rad_per_s",
        "object_position_m",
        "object_angle_rad",
        "object_angular_velocity_rad_per_s",
        "object_3d",
        "instance",
        "description",
    )

    def __init__(self, k, time_ns, active_controller, q_rad, qdot_rad_per_s,
                 object_position_m=None, object_angle_rad=None,
                 object_angular_velocity_rad_per_s=None, description=None, object_3d=None, instance=None):
        self.k = k
        self.time_ns = time_ns
        self.active_controller = active_controller
        self.q_rad = q_rad
        self.qdot_rad_per_s = qdot_rad_per_s
        self.object_position_m = object_position_m
        self.object_angle_rad = object_angle_rad
        self.object_angular_velocity_rad_per_s = object_angular_velocity_rad_per_s
        self.object_3d = object_3d
        self.instance = instance
        self.description = description

    @property
    def time_s(self):
        return self.time_ns * 1e-9

    @property
    def joint_count(self):
        return len(self.q_rad)

    def __repr__(self):
        return (f"Observation(k={self.k}, time_ns={self.time_ns}, active_controller={self.active_controller!r}, "
                f"q_rad={self.q_rad}, qdot_rad_per_s={self.qdot_rad_per_s}, "
                f"object_position_m={self.object_position_m}, object_angle_rad={self.object_angle_rad}, "
                f"object_angular_velocity_rad_per_s={self.object_angular_velocity_rad_per_s}, "
                f"object_3d={self.object_3d})")


def _opt_float(m, name, what):
    v = _field(m, name, (int, float), what, nullable=True)
    return None if v is None else float(v)


_FLOAT = frozenset((float,))


def decode_state(payload, description=None):
    """``State`` payload ⇒ :class:`Observation`. Every field is required (``nil`` for an absent
    optional value), as the plant always publishes them all."""
    m = _unpack(payload, "state")
    # Fast path: what a planar Rust plant sends, checked with one type test per field (a
    # controller decodes a state every period); anything else takes the checked path, which
    # names what is wrong, and gives the same Observation for what is valid.
    g = m.get
    k, time_ns, active, instance = g("k"), g("time_ns"), g("active_controller"), g("instance")
    q, qd, p = g("q_rad"), g("qdot_rad_per_s"), g("object_position_m")
    angle, rate = g("object_angle_rad"), g("object_angular_velocity_rad_per_s")
    if (
        type(k) is int and type(time_ns) is int and k >= 0 and time_ns >= 0
        and type(active) is str and type(instance) is str
        and type(q) is list and type(qd) is list and len(qd) == len(q)
        and _FLOAT.issuperset(map(type, q)) and _FLOAT.issuperset(map(type, qd))
        and (p is None and "object_position_m" in m or type(p) is list and len(p) == 2 and _FLOAT.issuperset(map(type, p)))
        and (angle is None and "object_angle_rad" in m or type(angle) is float)
        and (rate is None and "object_angular_velocity_rad_per_s" in m or type(rate) is float)
        and g("object_3d") is None
    ):
        return Observation(k, time_ns, active, q, qd, p, angle, rate, description, None, instance)
    return _decode_state_checked(m, description)


def _decode_state_checked(m, description):
    """A decoded ``State`` map ⇒ :class:`Observation`, every field checked (the error names the
    first wrong one)."""
    what = "state"
    k = _field(m, "k", int, what)
    time_ns = _field(m, "time_ns", int, what)
    active = _field(m, "active_controller", str, what)
    instance = _field(m, "instance", str, what)
    q = _floats(m, "q_rad", what)
    qd = _floats(m, "qdot_rad_per_s", what, length=len(q))
    p = _floats(m, "object_position_m", what, length=2, nullable=True)
    angle = _opt_float(m, "object_angle_rad", what)
    rate = _opt_float(m, "object_angular_velocity_rad_per_s", what)
    # Optional on the wire: planar plants that predate it do not send it.
    o = m.get("object_3d")
    if o is not None:
        if not isinstance(o, dict):
            raise ProtocolError(f"{what}: field 'object_3d' has type {type(o).__name__}")
        o = {name: _floats(o, name, what + ".object_3d", length=n, nullable=True) for name, n in OBJECT_3D_FIELDS}
    if k < 0 or time_ns < 0:
        raise ProtocolError(f"{what}: negative k or time_ns")
    return Observation(k, time_ns, active, q, qd, p, angle, rate, description, o, instance)


def decode_event(payload):
    """``Event`` payload ⇒ dict with its tag ``event`` (e.g. ``"run_finished"``) beside the
    variant's fields (``run_finished``: ``k``, ``reason`` = ``{"kind": "completed"}``, …)."""
    what = "event"
    e = _unpack(payload, what)
    _field(e, "event", str, what)
    return e


#: Reasons of ``command_rejected`` that end a controller's run when its own command is rejected
#: (same id and instance), each with why: none of its commands would be applied. Other reasons
#: are counted (``wrong_step``, ``not_active``: a late answer after a fault policy moved on).
FATAL_REJECTIONS = {
    "duplicate_id": "another process has bound this controller id, none of its commands will be applied",
    "no_token": "the plant does not see this process's liveliness token",
    "wrong_length": "not one torque per joint of the plant",
    "non_finite": "a torque is not finite",
    "undecodable": "the plant could not decode it",
}


def rejection_of(event, controller_id, instance):
    """The reason ``kind`` if ``event`` is a ``command_rejected`` of this controller's own command
    (its ``controller_id`` and ``instance``), else ``None``."""
    if event.get("event") != "command_rejected":
        return None
    if event.get("controller_id") != controller_id or event.get("instance") != instance:
        return None
    reason = event.get("reason")
    kind = reason.get("kind") if isinstance(reason, dict) else None
    return kind if isinstance(kind, str) else "unknown"


class StateOrder:
    """Which states of the plant's instance a controller acts on: ``k`` never below the highest
    seen, and never one it already answered (the plant's ``k`` only grows; it re-publishes a
    state at the same ``k`` only to hand it to another controller)."""

    __slots__ = ("highest_seen", "last_answered")

    def __init__(self):
        self.highest_seen = None
        self.last_answered = None

    def admit(self, k):
        """Whether state ``k`` is in order (and, if so, notes it as seen)."""
        stale = (self.highest_seen is not None and k < self.highest_seen) or (
            self.last_answered is not None and k <= self.last_answered)
        if not stale:
            self.highest_seen = k
        return not stale

    def answered(self, k):
        self.last_answered = k


def validate_torques(torques, joint_count):
    """The user's return value ⇒ a list of ``joint_count`` finite floats, or :class:`CommandError`
    naming the problem (wrong type, wrong length, a non-number, NaN or infinity at an index)."""
    if torques is None:
        raise CommandError(f"step() returned None; expected {joint_count} torques (N·m)")
    if isinstance(torques, (str, bytes, dict)) or not hasattr(torques, "__len__"):
        raise CommandError(
            f"step() returned a {type(torques).__name__}; expected a sequence of {joint_count} torques (N·m)")
    n = len(torques)
    if n != joint_count:
        raise CommandError(f"step() returned {n} torques; the plant has {joint_count} joints")
    if type(torques) is list and all(type(t) is float and t - t == 0.0 for t in torques):
        return torques  # fast path: finite floats (t - t is NaN for NaN and ±inf)
    out = [0.0] * n
    for i, t in enumerate(torques):
        if isinstance(t, bool) or not isinstance(t, Real):
            # numpy scalars are Real; anything else (str, None, complex…) is refused.
            raise CommandError(f"torques[{i}] = {t!r} is a {type(t).__name__}, not a real number")
        f = float(t)
        if not math.isfinite(f):
            raise CommandError(f"torques[{i}] = {f} is not finite (NaN or infinity)")
        out[i] = f
    return out


def validate_signals(signals):
    """Optional diagnostic values of the law ⇒ a list of ``[name, float]`` pairs (the schema's
    ``Command.signals``), or :class:`CommandError`. Accepts a mapping ``{name: value}`` or an
    iterable of ``(name, value)`` pairs; ``None`` or empty gives ``[]``."""
    if not signals:
        return []
    if type(signals) is dict:
        # Fast path: str names, float values (packed as [name, value] arrays).
        for name, value in signals.items():
            if type(name) is not str or not name or type(value) is not float:
                break
        else:
            return list(signals.items())
    items = signals.items() if hasattr(signals, "items") else signals
    out = []
    try:
        for pair in items:
            name, value = pair
            if not isinstance(name, str) or not name:
                raise CommandError(f"signal name {name!r} is not a non-empty string")
            if isinstance(value, bool) or not isinstance(value, Real):
                raise CommandError(f"signal {name!r} = {value!r} is a {type(value).__name__}, not a real number")
            out.append([name, float(value)])
    except (TypeError, ValueError) as e:
        if isinstance(e, CommandError):
            raise
        raise CommandError(f"signals must be a mapping name -> value or (name, value) pairs: {e}") from None
    return out


def encode_command(k, controller_id, torques_nm, instance=None, signals=None):
    """``Command`` ⇒ MessagePack map ``{k, controller_id, torques_nm, instance[, signals]}``
    (torques as float64, as the Rust encoder writes them; ``signals``, a list of
    ``[name, value]`` pairs, is omitted when empty, as the Rust encoder does)."""
    m = {"k": k, "controller_id": controller_id, "torques_nm": torques_nm, "instance": instance}
    if signals:
        m["signals"] = signals
    return msgpack.packb(m, use_bin_type=True, use_single_float=False)


def encode_activate_request(controller_id):
    """``ActivateRequest`` (a swap request on ``handsim/<s>/control/active``)."""
    return msgpack.packb({"controller_id": controller_id}, use_bin_type=True)
