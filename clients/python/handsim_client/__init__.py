"""handsim-client: a handsim controller in Python.

Write one function, ``step(obs) -> torques``, and hand it to :func:`run`::

    import handsim_client

    def step(obs):
        return [-0.05 * v for v in obs.qdot_rad_per_s]

    summary = handsim_client.run(step, endpoint="tcp/127.0.0.1:7447", controller_id="py")

:func:`run` does the rest of the protocol of ``handsim-schemas`` (see ``protocol``): it opens
a Zenoh session configured like the Rust controllers (peer, multicast scouting off, connect to
the plant's endpoint), fetches and checks the plant's Description, subscribes to the states,
declares the liveliness token ``handsim/<session>/controllers/<id>/<instance>``, answers each State ``k``
addressed to it with Command ``k``, calls ``reset()`` when it takes over, and returns a
:class:`Summary` when the plant publishes ``run_finished``.
"""

from .protocol import (
    SCHEMA_VERSION,
    ENCODING,
    CommandError,
    ProtocolError,
    Observation,
    decode_description,
    decode_event,
    decode_state,
    encode_command,
    is_valid_name,
    keys,
    validate_signals,
    validate_torques,
)
from .client import DEFAULT_ENDPOINT, HandsimError, PlantGone, Rejected, RunTimeout, Summary, run, zenoh_config

__all__ = [
    "SCHEMA_VERSION",
    "ENCODING",
    "CommandError",
    "HandsimError",
    "Observation",
    "ProtocolError",
    "Summary",
    "RunTimeout",
    "PlantGone",
    "Rejected",
    "DEFAULT_ENDPOINT",
    "decode_description",
    "decode_event",
    "decode_state",
    "encode_command",
    "is_valid_name",
    "keys",
    "run",
    "validate_signals",
    "validate_torques",
    "zenoh_config",
]
