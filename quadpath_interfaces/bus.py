"""The zenoh bus: key names (DESIGN §7, contract) and how every program opens its session.

Peer mode, multicast scouting off, explicit ``tcp/127.0.0.1:<port>`` endpoints only.  The simulator
listens on the bus endpoint; the others connect to it (or to whatever endpoints they are given, e.g.
a router).  Peers do not route for each other, so each session also listens on an ephemeral loopback
port and gossip over the established sessions introduces the peers to one another: a full mesh
without multicast."""

from __future__ import annotations

import json
import logging

log = logging.getLogger(__name__)

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
DEFAULT_VEHICLE = "quad"
#: How a session retries an endpoint that is not listening yet (the programs of a stack start together,
#: the simulator's listener a few tenths of a second after the others dial it).  zenoh's default
#: (1 s, doubling) kept every autopilot and guidance waiting half a second to a second at start-up
#: (measured: open returned 0.50 s and the first sample arrived 1.0 s after a listener that came up at
#: 0.20 s; with these, 0.25 s and 0.25 s).  On loopback a refused attempt costs nothing.
CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 1000, "period_increase_factor": 1.5}


def truth_key(vehicle: str) -> str:
    return f"quadpath/{vehicle}/truth"


def sim_key(vehicle: str, op: str = "**") -> str:
    """Simulation-control queryables: reset, wind, pause, resume, status."""
    return f"quadpath/{vehicle}/sim/{op}"


def autopilot_status_key(vehicle: str) -> str:
    return f"quadpath/{vehicle}/autopilot/status"


def guidance_status_key(vehicle: str) -> str:
    return f"quadpath/{vehicle}/guidance/status"


def guidance_run_key(vehicle: str) -> str:
    """A guidance serving a campaign takes its runs here (``python -m guidance --serve``)."""
    return f"quadpath/{vehicle}/guidance/run"


def check_loopback(endpoint: str) -> str:
    """Endpoints are tcp/127.0.0.1:port (the project never leaves loopback by default)."""
    if not endpoint.startswith("tcp/") or ":" not in endpoint[4:]:
        raise ValueError(f"zenoh endpoint must look like tcp/127.0.0.1:7447, not {endpoint!r}")
    return endpoint


def open_session(listen: list[str] | None = None, connect: list[str] | None = None):
    """Open a zenoh peer session with multicast scouting disabled and explicit endpoints."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "true")
    listen = listen or ["tcp/127.0.0.1:0"]
    config.insert_json5("listen/endpoints", json.dumps([check_loopback(e) for e in listen]))
    config.insert_json5("connect/endpoints", json.dumps([check_loopback(e) for e in (connect or [])]))
    config.insert_json5("connect/retry", json.dumps(CONNECT_RETRY))
    session = zenoh.open(config)
    log.debug("zenoh session: listen %s connect %s", listen, connect)
    return session


def reply_json(query, payload: dict) -> None:
    query.reply(query.key_expr, json.dumps(payload))


def query_json(session, key: str, payload: dict | None = None, timeout_s: float = 5.0) -> dict:
    """Ask one queryable and return its JSON answer (raises TimeoutError if nobody answers)."""
    body = json.dumps(payload or {})
    for reply in session.get(key, payload=body, timeout=timeout_s):
        if reply.ok is not None:
            return json.loads(reply.ok.payload.to_bytes())
        raise RuntimeError(f"{key}: {reply.err.payload.to_bytes().decode(errors='replace')}")
    raise TimeoutError(f"no answer from {key} within {timeout_s} s")
