"""The lockstep loop over Zenoh (the Python twin of the Rust controller service).

```
open a peer session (multicast scouting and gossip off, the bus credentials) that connects
  to the plant's endpoint
fetch the Description (query on handsim/<s>/description, every reply read, retried): the
  first that decodes, names this session, has an instance and fits is the plant's
declare: state subscriber (a FIFO channel), event subscriber, command publisher (congestion control Block)
declare the liveliness token handsim/<s>/controllers/<id>/<instance>   (after the subscribers, so that
  the plant, which waits for the token, never publishes a state nobody receives)
for each State of the plant's instance, in k order:
  if state.active_controller == id → (reset on takeover) → step → Command k
on command_rejected of its own id and instance: a reason of FATAL_REJECTIONS raises Rejected;
  wrong_step and not_active are counted
on run_finished: undeclare the token, close the session, return a Summary
```
States addressed to another controller are only counted (standby): this controller is ready
to take over at a step boundary. States of another instance (another peer publishing on the
state key) and states with a ``k`` below the highest seen or already answered are ignored and
counted. Without the description (``fetch_description_first=False``) the plant's instance is
the one of the first state.
"""

import json
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Optional

import zenoh

from . import credentials as bus_credentials
from .protocol import (
    ENCODING,
    SCHEMA_VERSION,
    FATAL_REJECTIONS,
    ProtocolError,
    StateOrder,
    decode_description,
    decode_event,
    decode_state,
    encode_command,
    is_valid_name,
    keys,
    rejection_of,
    validate_signals,
    validate_torques,
)

#: The plant's default loopback endpoint (``bus::config::DEFAULT_ENDPOINT``).
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class HandsimError(Exception):
    """The run could not be carried out (no plant, incompatible plant, …)."""


class RunTimeout(HandsimError):
    """No plant answered, or no state arrived, within the given time."""


class Rejected(HandsimError):
    """The plant rejected this controller's own command as ``duplicate_id``: another process has
    bound its id."""


class PlantGone(HandsimError):
    """The plant's liveliness token disappeared before the run finished (its process exited
    or was killed)."""


@dataclass
class Summary:
    """What :func:`run` did."""

    controller_id: str
    #: Commands sent.
    answered: int = 0
    first_k: Optional[int] = None
    last_k: Optional[int] = None
    #: Times this controller became the active one (each followed by ``reset()``).
    takeovers: int = 0
    #: States addressed to another controller.
    standby_states: int = 0
    undecodable_states: int = 0
    #: States of another instance than the plant's (ignored).
    foreign_states: int = 0
    #: States of the plant's instance with a ``k`` already answered or below the highest seen
    #: (ignored).
    stale_states: int = 0
    #: Rejections of its own commands that did not end the run (all but ``duplicate_id``).
    rejected: int = 0
    #: Description replies skipped before the plant's, each named with why.
    skipped_descriptions: list = field(default_factory=list)
    #: The ``run_finished`` event's ``reason`` (e.g. ``{"kind": "completed"}``), or ``None``.
    finished: Optional[dict] = None
    #: The ``k`` of the ``run_finished`` event.
    finished_k: Optional[int] = None
    #: The plant's Description (``None`` when not fetched).
    description: Optional[dict] = field(default=None, repr=False)
    #: Wall-clock seconds from the first to the last command sent.
    active_s: float = 0.0

    @property
    def completed(self):
        return self.finished is not None and self.finished.get("kind") == "completed"

    @property
    def steps_per_s(self):
        """Commands per wall-clock second while active (0 with fewer than two commands)."""
        if self.answered < 2 or self.active_s <= 0:
            return 0.0
        return (self.answered - 1) / self.active_s

    def as_dict(self):
        return {
            "controller_id": self.controller_id,
            "answered": self.answered,
            "first_k": self.first_k,
            "last_k": self.last_k,
            "takeovers": self.takeovers,
            "standby_states": self.standby_states,
            "undecodable_states": self.undecodable_states,
            "foreign_states": self.foreign_states,
            "stale_states": self.stale_states,
            "rejected": self.rejected,
            "skipped_descriptions": list(self.skipped_descriptions),
            "finished": self.finished,
            "finished_k": self.finished_k,
            "steps_per_s": round(self.steps_per_s, 1),
        }


def zenoh_config(endpoint=DEFAULT_ENDPOINT, low_latency=False, link_lease_ms=None, config_file=None,
                 credentials=None):
    """The Zenoh config of a controller session, as ``bus::config`` builds it for
    ``Role::Controller``: peer mode, multicast scouting and gossip off, listen nowhere, connect
    to ``endpoint`` (retrying quickly for up to 10 s, then fail) with the user and password of
    the ``credentials`` file (default: this user's file of a loopback endpoint's port; see
    :mod:`handsim_client.credentials`). ``low_latency`` must match the plant's. A
    ``config_file`` (JSON5) is used verbatim instead of all of this."""
    if config_file is not None:
        return zenoh.Config.from_file(str(config_file))
    c = zenoh.Config()
    settings = [
        ("mode", '"peer"'),
        ("scouting/multicast/enabled", "false"),
        # Gossip would connect this session to any listener a peer tells of: a stranger's.
        ("scouting/gossip/enabled", "false"),
        ("listen/endpoints", "[]"),
        ("connect/endpoints", json.dumps([endpoint])),
        ("connect/timeout_ms", "10000"),
        ("connect/exit_on_failure", "true"),
        ("connect/retry", "{ period_init_ms: 50, period_max_ms: 500, period_increase_factor: 2 }"),
    ]
    path = credentials if credentials is not None else bus_credentials.default_path(endpoint)
    if path is not None:
        try:
            user, password = bus_credentials.load(path)
        except bus_credentials.CredentialsError as e:
            raise HandsimError(str(e)) from None
        settings += [("transport/auth/usrpwd/user", json.dumps(user)),
                     ("transport/auth/usrpwd/password", json.dumps(password))]
    if low_latency:
        settings += [("transport/unicast/lowlatency", "true"), ("transport/unicast/qos/enabled", "false")]
    if link_lease_ms is not None:
        settings.append(("transport/link/tx/lease", str(int(link_lease_ms))))
    for key, value in settings:
        try:
            c.insert_json5(key, value)
        except Exception as e:
            raise HandsimError(f"zenoh config {key} = {value}: {e}") from None
    return c


def fetch_description(session, session_name, timeout_s, fits=None):
    """Queries ``handsim/<s>/description`` until the plant answers (or ``timeout_s`` passes) ⇒
    ``(description, skipped)``. Every reply is read: one that does not decode, names another
    session, has no instance or fails ``fits(description)`` (which raises) is skipped and named
    in ``skipped`` (another peer may answer on the key too); the first valid one is the plant's.
    Without one, :class:`RunTimeout` names what was received."""
    key = keys.description(session_name)
    give_up = time.monotonic() + timeout_s
    skipped = []
    while True:
        # Every queryable, every reply (by default Zenoh keeps one reply per key, which may be
        # another peer's rather than the plant's).
        for reply in session.get(key, target=zenoh.QueryTarget.ALL, consolidation=zenoh.ConsolidationMode.NONE,
                                 timeout=0.5):
            if reply.ok is None:
                skipped.append("an error reply")
                continue
            payload = reply.ok.payload.to_bytes()
            try:
                d = decode_description(payload)
            except ProtocolError as e:
                skipped.append(f"undecodable ({len(payload)} bytes: {e})")
                continue
            if d["session"] != session_name:
                skipped.append(f"of session {d['session']!r}, not {session_name!r}")
            elif not d["instance"]:
                skipped.append(f"scenario {d['scenario']!r} without an instance")
            else:
                try:
                    if fits is not None:
                        fits(d)
                    return d, skipped
                except ProtocolError as e:
                    skipped.append(f"instance {d['instance']!r} does not fit: {e}")
        if time.monotonic() >= give_up:
            received = f"{len(skipped)} invalid replies: {'; '.join(skipped)}" if skipped else "no reply"
            raise RunTimeout(f"no valid plant description on {key} within {timeout_s} s ({received})")
        time.sleep(0.02)


def check_description(description, joint_count=None, space=None):
    if description["schema_version"] != SCHEMA_VERSION:
        raise ProtocolError(
            f"plant speaks schema version {description['schema_version']}, this client {SCHEMA_VERSION}")
    if space is not None and description["space"] != space:
        raise ProtocolError(f"the plant is {description['space']}, the controller is for a {space} plant")
    if joint_count is not None and description["joint_count"] != joint_count:
        raise ProtocolError(
            f"plant has {description['joint_count']} joints, the controller expects {joint_count}")


def _split(result):
    """``torques`` or ``(torques, signals)`` with ``signals`` a mapping."""
    if isinstance(result, tuple) and len(result) == 2 and hasattr(result[1], "items"):
        return result[0], result[1]
    return result, None


def _call_step(controller):
    if callable(getattr(controller, "step", None)):
        return controller.step
    if callable(controller):
        return controller
    raise TypeError("run() needs a function step(obs) -> torques, or an object with a step(obs) method")


def run(
    step,
    endpoint=DEFAULT_ENDPOINT,
    controller_id="python",
    session="default",
    reset=None,
    joint_count=None,
    space=None,
    fetch_description_first=True,
    start_timeout_s=30.0,
    idle_timeout_s=None,
    wait="block",
    low_latency=False,
    link_lease_ms=None,
    zenoh_config_file=None,
    credentials=None,
    express=True,
    signals=None,
):
    """Runs ``step`` as controller ``controller_id`` of the plant at ``endpoint`` until the run
    finishes; returns a :class:`Summary`.

    ``step(obs) -> torques``: ``obs`` is an :class:`~handsim_client.Observation`; return one
    torque (N·m) per joint (list, tuple, numpy array). A wrong length or a NaN/infinite value
    raises :class:`~handsim_client.CommandError` here, before anything is sent. ``step`` may
    also be an object with ``step(obs)`` and optionally ``reset()``; ``reset`` (or the object's
    ``reset``) is called each time this controller takes over, before its first ``step``.

    Diagnostic signals (recorded by the plant as ``controller.<name>`` columns, so that a
    scenario's expectations on them can be checked): return ``(torques, {name: value})`` from
    ``step``, or pass ``signals`` (a function of no argument returning such a mapping, called
    after each ``step``), or give the controller object a ``signals()`` method.

    ``joint_count`` and ``space`` (``"planar"`` or ``"spatial"``), when given, are checked
    against the plant's description before anything starts.

    ``credentials``: the plant's bus credentials file (``handsim plant --credentials FILE``, or
    the path it prints); default: this user's file of the endpoint's loopback port, which the
    plant creates (see :mod:`handsim_client.credentials`).

    An exception from ``step`` (or Ctrl-C) ends the run: the liveliness token is withdrawn,
    the session closed (the plant sees ``controller_left``) and the exception propagates.
    """
    if not is_valid_name(controller_id) or not is_valid_name(session):
        raise ValueError(f"invalid session {session!r} or controller id {controller_id!r} "
                         "(1-64 of A-Z a-z 0-9 - _ .)")
    if wait not in ("block", "spin"):
        raise ValueError(f"wait must be 'block' or 'spin', not {wait!r}")
    step_fn = _call_step(step)
    if reset is None and callable(getattr(step, "reset", None)):
        reset = step.reset
    if signals is None and callable(getattr(step, "signals", None)):
        signals = step.signals

    conf = zenoh_config(endpoint, low_latency, link_lease_ms, zenoh_config_file, credentials)
    try:
        z = zenoh.open(conf)
    except Exception as e:
        raise HandsimError(f"cannot open a Zenoh session to {endpoint}: {e}") from None
    token = None
    declared = []
    # The idle watch (block mode with idle_timeout_s): stopped before the session closes.
    done, watcher = threading.Event(), None
    try:
        description = None
        skipped = []
        if fetch_description_first:
            description, skipped = fetch_description(
                z, session, start_timeout_s, lambda d: check_description(d, joint_count, space))
            n = description["joint_count"]
        else:
            n = joint_count
        plant_instance = description["instance"] if description is not None else None

        # States come through a Zenoh FIFO channel: Zenoh's thread queues them without the
        # interpreter's lock, and the loop waits in recv() without it (one thread hand-off per
        # state, not two). Events and the plant's liveliness come by callback: a rejection that
        # ends nothing is counted there; what ends the run is noted, and an empty sample put on
        # the state key for this session alone (never sent) wakes the loop to read the note.
        summary = Summary(controller_id=controller_id, description=description, skipped_descriptions=skipped)
        notices = []  # (kind, detail): "finished" (event), "rejected" (reason, event), "gone", "idle"
        state_key = keys.state(session)

        def notice(kind, detail=None):
            notices.append((kind, detail))
            z.put(state_key, b"", allowed_destination=zenoh.Locality.SESSION_LOCAL)

        instance = str(z.zid())

        def on_event(sample):
            try:
                ev = decode_event(sample.payload.to_bytes())
            except ProtocolError:
                return
            if ev["event"] == "run_finished":
                notice("finished", ev)
                return
            reason = rejection_of(ev, controller_id, instance)
            if reason in FATAL_REJECTIONS:
                notice("rejected", (reason, ev))
            elif reason is not None:
                summary.rejected += 1

        def on_plant_token(sample):
            if sample.kind == zenoh.SampleKind.DELETE:
                notice("gone")

        states = z.declare_subscriber(state_key)
        declared.append(states)
        declared.append(z.declare_subscriber(keys.event(session), on_event))
        declared.append(z.liveliness().declare_subscriber(keys.plant_token(session), on_plant_token, history=True))
        pub = z.declare_publisher(
            keys.command(session),
            encoding=zenoh.Encoding(ENCODING),
            congestion_control=zenoh.CongestionControl.BLOCK,
            express=express,
        )
        declared.append(pub)
        token = z.liveliness().declare_token(keys.controller_token(session, controller_id, instance))

        order = StateOrder()
        was_active = False
        first_t = last_t = None
        recv, try_recv = states.recv, states.try_recv
        spin = wait == "spin"
        # (No sched_yield on Windows: sleep(0) there.)
        yield_cpu = getattr(os, "sched_yield", None) or (lambda: time.sleep(0))
        last_state = [time.monotonic()]
        if idle_timeout_s is not None and not spin:
            def watch():
                while not notices and not done.is_set():
                    left = last_state[0] + idle_timeout_s - time.monotonic()
                    if left <= 0:
                        notice("idle")
                        return
                    done.wait(min(left, 0.1))

            watcher = threading.Thread(target=watch, name="handsim-idle-watch", daemon=True)
            watcher.start()
        while True:
            if spin:
                sample = try_recv()
                while sample is None:
                    # Releases the interpreter's lock for the callbacks and lets this process's
                    # Zenoh threads run (sleep(0) does not yield the core: 3x slower round trips).
                    yield_cpu()
                    if idle_timeout_s is not None and time.monotonic() - last_state[0] > idle_timeout_s:
                        notice("idle")
                    sample = try_recv()
            else:
                sample = recv()
            payload = sample.payload.to_bytes()
            if not payload and notices:
                kind, detail = notices[0]
                if kind == "finished":
                    summary.finished = detail.get("reason")
                    summary.finished_k = detail.get("k")
                    break
                if kind == "rejected":
                    reason, ev = detail
                    raise Rejected(f"the plant rejected command {ev.get('k')} of controller {controller_id!r} "
                                   f"(instance {instance}) as {reason}: {FATAL_REJECTIONS[reason]}")
                if kind == "gone":
                    raise PlantGone(f"the plant of session {session!r} left without finishing the run "
                                    f"(last state answered: {summary.last_k}): its process exited or was killed")
                raise RunTimeout(f"no state for {idle_timeout_s} s")
            last_state[0] = time.monotonic()
            try:
                obs = decode_state(payload, description)
            except ProtocolError:
                summary.undecodable_states += 1
                continue
            if plant_instance is None:
                plant_instance = obs.instance
            if obs.instance != plant_instance:
                summary.foreign_states += 1
                continue
            if not order.admit(obs.k):
                summary.stale_states += 1
                continue
            if obs.active_controller != controller_id:
                was_active = False
                summary.standby_states += 1
                continue
            if n is None:
                n = len(obs.q_rad)
            if not was_active:
                if reset is not None:
                    reset()
                summary.takeovers += 1
                was_active = True
            torques, sig = _split(step_fn(obs))
            torques = validate_torques(torques, n)
            if signals is not None:
                sig = signals()
            order.answered(obs.k)
            pub.put(encode_command(obs.k, controller_id, torques, instance, validate_signals(sig) if sig else None))
            last_t = time.perf_counter()
            if first_t is None:
                first_t = last_t
                summary.first_k = obs.k
            summary.answered += 1
            summary.last_k = obs.k
        if first_t is not None:
            summary.active_s = last_t - first_t
        return summary
    finally:
        done.set()
        if watcher is not None:
            watcher.join()
        if token is not None:
            try:
                token.undeclare()
            except Exception:
                pass
        for d in reversed(declared):
            try:
                d.undeclare()
            except Exception:
                pass
        z.close()
